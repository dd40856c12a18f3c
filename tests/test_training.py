from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.catalog import Contact, load_catalog, shipped_catalog
from tipforge.contact import TipShape
from tipforge.defaults import MIN_AREA_POINTS
from tipforge.errors import GeometryError
from tipforge.training import catalog_areas, contact_on_mesh, snap_to_surface


def test_training_catalog_gives_twelve_labelled_areas():
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)
    assert [a.area_id for a in areas] == list(range(12))
    assert sorted({a.label for a in areas}) == ["corner", "curved", "edge"]
    for a in areas:
        assert len(a.area.points) >= MIN_AREA_POINTS
        assert np.all(TipShape().contains(a.area.points))
        # both fingers of a grasp oppose each other (antipodal)
    for k in range(0, 12, 2):
        assert np.dot(areas[k].normal, areas[k + 1].normal) < -0.999


def test_snapped_normals_at_edge_and_corner():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    _, n_edge, _ = snap_to_surface(box, [0.02, 0.02, 0.0])
    assert np.allclose(n_edge, np.array([1, 1, 0]) / np.sqrt(2))
    _, n_corner, _ = snap_to_surface(box, [0.02, 0.02, 0.02])
    assert np.allclose(n_corner, np.ones(3) / np.sqrt(3))
    q, n_face, d = snap_to_surface(box, [0.0205, 0.003, 0.001])
    assert np.allclose(n_face, [1, 0, 0]) and np.isclose(d, 0.0005)
    assert np.allclose(q, [0.02, 0.003, 0.001])


def test_contact_far_from_surface_is_named():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    with pytest.raises(GeometryError, match=r"object 'x'.*5\.00 mm from the surface"):
        contact_on_mesh(box, Contact((0.025, 0, 0), (0, 0, 1), "flat"), "object 'x'")


SCANNED = """catalog: scanned
objects:
  - name: {name}
    shape: {{type: box, extents: [0.04, 0.05, 0.06]}}
{extra}    grasps:
      - name: across x
        contacts:
          - {{point: [0.02, 0.0, 0.0], pointing: [0, 0, -1], label: flat}}
          - {{point: [-0.02, 0.0, 0.0], pointing: [0, 0, -1], label: flat}}
"""


def test_training_areas_on_a_scan_and_on_a_cloud_file_match_the_mesh(tmp_path):
    """Eq. 1-2 on the observed points: a two-view scan of a box (cameras at ±x) and a cloud
    file sampled from it give the face areas the mesh gives (flat within 0.05 mm, as many
    points within a fifth); a contact on a face no camera saw is an error naming it."""
    import open3d as o3d

    from tipforge.contact import difference
    from tipforge.sampling import sample_surface

    box = trimesh.creation.box(extents=[0.04, 0.05, 0.06])
    cloud = sample_surface(box, 1e6, np.random.default_rng(4))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    pcd.normals = o3d.utility.Vector3dVector(cloud.normals)
    o3d.io.write_point_cloud(str(tmp_path / "box.ply"), pcd)
    areas = {}
    for name, extra in (("mesh", ""), ("scan", "    views: {count: 2}\n"),
                        ("file", "    cloud: {path: box.ply}\n")):
        text = SCANNED.format(name=name, extra=extra)
        if name == "file":
            text = text.replace("    shape: {type: box, extents: [0.04, 0.05, 0.06]}\n", "")
        (tmp_path / f"{name}.yaml").write_text(text)
        areas[name] = catalog_areas(load_catalog(tmp_path / f"{name}.yaml"), TipShape(), 1e6,
                                    seed=0)
    flat = np.zeros((1, 3))
    for name in ("scan", "file"):
        for got, want in zip(areas[name], areas["mesh"], strict=True):
            assert np.allclose(got.normal, want.normal, atol=1e-3), name
            assert np.linalg.norm(got.center - want.center) < 1e-3, name
            assert np.sqrt(difference(flat, got.area)) < 5e-5, name
            assert abs(len(got.area.points) - len(want.area.points)) < len(want.area.points) / 5
    (tmp_path / "unseen.yaml").write_text(
        SCANNED.format(name="scan", extra="    views: {count: 2}\n")
        .replace("[0.02, 0.0, 0.0], pointing: [0, 0, -1]",
                 "[0.0, 0.025, 0.0], pointing: [0, 0, -1]"))
    with pytest.raises(GeometryError, match=r"object 'scan', grasp 'across x', contact 0: .*"
                                            r"from the nearest observed point"):
        catalog_areas(load_catalog(tmp_path / "unseen.yaml"), TipShape(), 1e6, seed=0)


def test_shipped_training_grasps_are_antipodal_so_each_pad_faces_its_closing_axis():
    """A training contact's frame is minus its outward normal; on a parallel gripper a pad's
    frame is its finger's, square to the closing axis (tipforge.frames.finger_frames). The two
    agree because every shipped example grasp is antipodal: its two normals oppose, so the
    pads square to that one axis face each other and the areas (and so the designs) are what
    the gripper's pads meet."""
    from tipforge.frames import contact_frame

    areas = catalog_areas(load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)
    by_grasp: dict[tuple[str, str], list] = {}
    for a in areas:
        by_grasp.setdefault((a.object, a.grasp), []).append(a)
    assert len(by_grasp) == 6
    for (obj, grasp), pair in by_grasp.items():
        assert len(pair) == 2, (obj, grasp)
        first, second = pair
        assert np.allclose(first.normal, -second.normal, atol=1e-9), (obj, grasp)
        f1 = contact_frame(first.normal, first.pointing)
        f2 = contact_frame(second.normal, second.pointing)
        assert np.allclose(f1[:, 2], -f2[:, 2], atol=1e-9)  # the pads face each other
        assert np.allclose(first.area.frame, f1)
