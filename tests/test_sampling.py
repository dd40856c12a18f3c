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
