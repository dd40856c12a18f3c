from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.errors import GeometryError
from tipforge.sampling import check_mesh, load_point_cloud, sample_surface


def test_sampling_is_deterministic_and_at_density():
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    a = sample_surface(mesh, 1e6, rng=5)
    b = sample_surface(mesh, 1e6, rng=5)
    c = sample_surface(mesh, 1e6, rng=6)
    assert np.array_equal(a.points, b.points) and np.array_equal(a.normals, b.normals)
    assert not np.array_equal(a.points, c.points)
    assert abs(len(a) - mesh.area * 1e6) < 0.02 * mesh.area * 1e6
    # on the surface, normals unit and outward
    r = np.linalg.norm(a.points, axis=1)
    assert np.all(r <= 0.03 + 1e-12) and np.all(r > 0.0295)
    assert np.allclose(np.linalg.norm(a.normals, axis=1), 1.0)
    assert np.all(np.sum(a.points * a.normals, axis=1) > 0)


def test_density_scales_the_count():
    mesh = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    n1 = len(sample_surface(mesh, 1e6, rng=0))
    n2 = len(sample_surface(mesh, 2e6, rng=0))
    assert abs(n2 / n1 - 2.0) < 0.02


@pytest.mark.parametrize(("mesh", "message"), [
    (trimesh.Trimesh(), "empty mesh"),
    (trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [2, 0, 0]], faces=[[0, 1, 2]]),
     "non-zero surface area"),
    (trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], faces=[[0, 1, 2]],
                     process=False), "finite vertices"),
    ("not a mesh", "trimesh.Trimesh"),
])
def test_bad_meshes(mesh, message):
    with pytest.raises(GeometryError, match=message):
        check_mesh(mesh)


def test_point_cloud_files_with_and_without_normals(tmp_path):
    import open3d as o3d

    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    cloud = sample_surface(mesh, 2e6, rng=0)
    with_n = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    with_n.normals = o3d.utility.Vector3dVector(cloud.normals)
    o3d.io.write_point_cloud(str(tmp_path / "with.ply"), with_n)
    bare = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    o3d.io.write_point_cloud(str(tmp_path / "bare.pcd"), bare)

    a = load_point_cloud(tmp_path / "with.ply")
    assert np.allclose(a.normals, cloud.normals, atol=1e-6)
    b = load_point_cloud(tmp_path / "bare.pcd")
    radial = b.points / np.linalg.norm(b.points, axis=1, keepdims=True)
    cos = np.sum(radial * b.normals, axis=1)
    # estimated, oriented outward: within a few degrees of the true normal everywhere
    assert np.mean(cos > 0.98) > 0.99

    with pytest.raises(GeometryError, match="does not exist"):
        load_point_cloud(tmp_path / "none.ply")
    (tmp_path / "x.xyz").write_text("0 0 0\n")
    with pytest.raises(GeometryError, match=r"\.ply or \.pcd"):
        load_point_cloud(tmp_path / "x.xyz")


def write_ply(path, points) -> str:
    """``points`` (rows of three numbers or of three words) as an ASCII PLY file without
    normals, written by hand so that a test decides every byte (a NaN included)."""
    rows = "".join(" ".join(str(x) for x in p) + "\n" for p in points)
    path.write_text(f"ply\nformat ascii 1.0\nelement vertex {len(points)}\nproperty double x\n"
                    f"property double y\nproperty double z\nend_header\n{rows}")
    return str(path)


PCD_HEADER = ("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
              "WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n")


def _binary_ply(path, points, normals=None):
    import open3d as o3d

    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, float)))
    if normals is not None:
        cloud.normals = o3d.utility.Vector3dVector(np.asarray(normals, float))
    o3d.io.write_point_cloud(str(path), cloud)
    return path


def _truncated(path):
    data = _binary_ply(path, np.random.default_rng(0).random((100, 3))).read_bytes()
    path.write_bytes(data[:len(data) // 2])


def _plane(path):
    grid = np.stack(np.meshgrid(np.arange(20.0), np.arange(20.0)), axis=-1).reshape(-1, 2)
    write_ply(path, np.column_stack([grid * 1e-3, np.zeros(len(grid))]))


SQUARE = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 1]]


@pytest.mark.parametrize(("name", "make", "message"), [
    ("empty.ply", lambda p: p.write_bytes(b""), "holds no readable points"),
    ("garbage.ply", lambda p: p.write_bytes(bytes(range(256)) * 4), "holds no readable points"),
    ("garbage.pcd", lambda p: p.write_bytes(bytes(range(256)) * 4), "holds no readable points"),
    ("none.ply", lambda p: write_ply(p, []), "holds no readable points"),
    ("nan.ply", lambda p: write_ply(p, [*SQUARE, ["nan", 1, 0]]),
     r"1 of its 5 points have non-finite coordinates \(the first: \[nan, 1\.0, 0\.0\] at "
     r"point 4\)"),
    ("inf.ply", lambda p: _binary_ply(p, [*SQUARE, [0, np.inf, 0], [np.nan, 0, 0]]),
     "2 of its 6 points have non-finite coordinates"),
    ("nan.pcd", lambda p: p.write_text(PCD_HEADER.format(n=2) + "0 0 0\nnan 1 0\n"),
     "1 of its 2 points have non-finite"),
    ("one.ply", lambda p: write_ply(p, [[1, 2, 3]]), "expected at least 2 points, got 1"),
    ("same.ply", lambda p: write_ply(p, [[1, 2, 3]] * 5),
     r"every one of its 5 points is at \[1\.0, 2\.0, 3\.0\]"),
    # open3d reads these "successfully", its points then partly uninitialised memory
    ("cut.ply", _truncated, "could not read it to its end"),
    ("word.ply", lambda p: write_ply(p, [*SQUARE, ["abc", 1, 0]]),
     "could not read it to its end"),
    ("cut.pcd", lambda p: p.write_text(PCD_HEADER.format(n=5) + "0 0 0\n1 0 0\n0 1 0\n"),
     "damaged ASCII PCD file .3 data rows where the header declares POINTS 5."),
    ("word.pcd", lambda p: p.write_text(PCD_HEADER.format(n=2) + "0 0 0\nabc 1 0\n"),
     "data row 2 holds 'abc', not a number"),
    ("zero-normals.ply", lambda p: _binary_ply(p, SQUARE, np.zeros((4, 3))),
     "4 of its 4 normals are not finite non-zero vectors"),
    ("twins.ply", lambda p: write_ply(p, SQUARE * 2), "repeat another one exactly"),
    ("plane.ply", _plane, "400 points give no consistent normal orientation .open3d: QH6239"),
])
def test_bad_point_cloud_files_fail_in_one_line_naming_the_file(tmp_path, name, make,
                                                                 message):
    path = tmp_path / name
    make(path)
    with pytest.raises(GeometryError, match=message) as info:
        load_point_cloud(path)
    assert str(info.value).startswith(f"point cloud {str(path)!r}")
    assert len(str(info.value).splitlines()) == 1, str(info.value)


def test_a_damaged_file_is_caught_whatever_open3d_is_told_to_print(tmp_path):
    """The failure is read from open3d's log: it is caught at warning level even where the
    caller silenced open3d, and the caller's level is back afterwards."""
    import open3d as o3d

    _truncated(tmp_path / "cut.ply")
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        with pytest.raises(GeometryError, match="could not read it to its end"):
            load_point_cloud(tmp_path / "cut.ply")
        assert o3d.utility.get_verbosity_level() == o3d.utility.VerbosityLevel.Error


def test_a_point_cloud_file_is_scaled_to_metres(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=30.0)  # millimetres
    cloud = sample_surface(mesh, 2e-2, rng=0)
    path = _binary_ply(tmp_path / "mm.ply", cloud.points, cloud.normals)
    metres = load_point_cloud(path, scale=0.001)
    assert np.allclose(metres.points, cloud.points / 1000)
    assert np.allclose(metres.normals, cloud.normals, atol=1e-6)
    for bad in (0, -1.0, float("nan"), True):
        with pytest.raises(GeometryError, match=r"mm\.ply'.*expected a scale > 0"):
            load_point_cloud(path, scale=bad)


def test_a_cloud_without_normals_gets_outward_ones(tmp_path):
    centre = np.array([0.1, -0.2, 0.05])
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    mesh.apply_translation(centre)
    points = sample_surface(mesh, 2e6, rng=1).points
    cloud = load_point_cloud(write_ply(tmp_path / "bare.ply", points.tolist()))
    assert np.allclose(cloud.points, points)
    assert np.mean(np.sum((cloud.points - centre) * cloud.normals, axis=1) > 0) > 0.99
