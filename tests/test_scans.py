"""Partial scans of a mesh by simulated depth cameras (tipforge.scans)."""

from __future__ import annotations

import numpy as np
import pytest

from tipforge.errors import GeometryError
from tipforge.rays import RayScene
from tipforge.scans import ScanSpec, camera_eyes, pinhole_rays, simulate_scan
from tipforge.shapes import build_shape

BOX = {"type": "box", "extents": [0.06, 0.04, 0.08]}


def _faces_seen(scan, box) -> set[tuple[int, int]]:
    """The box faces (axis, sign) holding at least 50 of the scan's points."""
    half = np.asarray(box.extents) / 2
    seen = set()
    for axis in range(3):
        for sign in (-1, 1):
            on = np.abs(scan.cloud.points[:, axis] - sign * half[axis]) < 1e-6
            if on.sum() >= 50:
                seen.add((axis, sign))
    return seen


def test_two_opposite_views_see_both_sides_and_one_view_sees_no_far_side():
    box = build_shape(BOX)
    two = simulate_scan(box, ScanSpec(views=2))
    # every point is on the true surface (no noise), and the cameras at azimuth 0° and 180°
    # see the box's +x and -x faces, and its top
    assert np.max(RayScene(box).distance(two.cloud.points)) < 1e-7
    assert {(0, 1), (0, -1), (2, 1)} <= _faces_seen(two, box)
    one = simulate_scan(box, ScanSpec(views=1))
    assert (0, 1) in _faces_seen(one, box) and (0, -1) not in _faces_seen(one, box)
    assert (2, -1) not in _faces_seen(two, box)  # the bottom, which no camera looks at
    assert set(np.unique(two.view)) == {0, 1} and set(np.unique(one.view)) == {0}


def test_normals_point_out_of_the_surface_towards_the_camera_that_saw_it():
    box = build_shape(BOX)
    scan = simulate_scan(box, ScanSpec(views=2))
    half = np.asarray(box.extents) / 2
    p, n = scan.cloud.points, scan.cloud.normals
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    # away from the edges (where the estimate mixes two faces) a face's points have its normal
    for axis, sign in ((0, 1), (0, -1), (2, 1)):
        others = [a for a in range(3) if a != axis]
        inner = (np.abs(p[:, axis] - sign * half[axis]) < 1e-6) & np.all(
            np.abs(p[:, others]) < half[others] - 0.005, axis=1)
        assert inner.sum() > 100
        assert np.min(sign * n[inner, axis]) > 0.99
    to_eye = scan.eyes[scan.view] - p
    assert np.all(np.sum(n * to_eye, axis=1) > 0)


def test_the_fused_cloud_has_the_pipelines_density_and_noise_is_seeded():
    box = build_shape(BOX)
    scan = simulate_scan(box, ScanSpec(views=2))
    top = scan.cloud.points[np.abs(scan.cloud.points[:, 2] - 0.04) < 1e-6]
    area = 0.06 * 0.04
    # one point per 1 mm voxel at most, and the top face seen almost whole
    assert 0.6 * area * 1e6 < len(top) <= area * 1e6 * 1.05
    a = simulate_scan(box, ScanSpec(views=1, noise=0.001, seed=3))
    b = simulate_scan(box, ScanSpec(views=1, noise=0.001, seed=3))
    c = simulate_scan(box, ScanSpec(views=1, noise=0.001, seed=4))
    assert np.array_equal(a.cloud.points, b.cloud.points)
    assert not np.array_equal(a.cloud.points, c.cloud.points)
    off = RayScene(box).distance(a.cloud.points)
    # the depth noise moves points along their rays, about σ off the surface (less at grazing
    # rays, where a step along the ray moves little off the face)
    assert 0.0003 < float(np.sqrt(np.mean(off ** 2))) < 0.0015


def test_pinhole_rays_cover_the_field_of_view():
    spec = ScanSpec(views=1, width_px=64, height_px=48, fov_deg=60.0)
    box = build_shape(BOX)
    (eye,), target = camera_eyes(box, spec)
    d = pinhole_rays(eye, target, spec)
    forward = (target - eye) / np.linalg.norm(target - eye)
    assert d.shape == (64 * 48, 3) and np.allclose(np.linalg.norm(d, axis=1), 1.0)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    # the pixel centres' horizontal angles reach just inside half the field of view, and no
    # ray is wider than the image's corner
    horizontal = np.degrees(np.arctan2(d @ right, d @ forward))
    assert 29.0 < float(np.max(np.abs(horizontal))) < 30.0
    corner = np.degrees(np.arctan(np.hypot(1, 48 / 64) * np.tan(np.radians(30))))
    assert float(np.degrees(np.max(np.arccos(np.clip(d @ forward, -1, 1))))) < corner
    assert np.isclose(np.linalg.norm(eye - target), 0.5)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("views", 0, "views to be a count in 1..8, got 0"),
    ("views", 2.5, "views to be a count in 1..8, got 2.5"),
    ("distance", -1.0, "distance > 0 m, got -1.0"),
    ("fov_deg", 180.0, "fov_deg in (0, 180) degrees, got 180.0"),
    ("noise", float("nan"), "noise ≥ 0 m, got nan"),
    ("seed", -1, "seed to be an integer ≥ 0, got -1"),
])
def test_a_bad_scan_spec_is_one_line_naming_the_field(field, value, message):
    kwargs = {"views": 1, field: value}
    with pytest.raises(GeometryError) as err:
        ScanSpec(**kwargs)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_scan_no_camera_sees_names_the_object():
    box = build_shape(BOX)
    with pytest.raises(GeometryError, match="scan of 'speck': no camera sees the object"):
        simulate_scan(box.apply_scale(1e-5), ScanSpec(views=1, width_px=8, height_px=8),
                      name="speck")


@pytest.mark.parametrize(("points", "message"), [
    (np.zeros((0, 3)), "scan.ply: expected at least 2 points, got 0"),
    (np.ones((1, 3)), "scan.ply: expected at least 2 points, got 1"),
    (np.ones((5, 3)), "scan.ply: every one of its 5 points is at [1.0, 1.0, 1.0]"),
    (np.array([[0, 0, 0], [np.nan, 0, 0]]), "Expected finite points of scan.ply, got"),
    (np.ones((4, 2)), "points of scan.ply with shape (n, 3), got (4, 2)"),
])
def test_a_bad_cloud_is_one_line_naming_it(points, message):
    from tipforge.sampling import check_cloud

    with pytest.raises(GeometryError) as err:
        check_cloud(points, "scan.ply")
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_scan_is_a_good_cloud():
    from tipforge.sampling import check_cloud

    scan = simulate_scan(build_shape(BOX), ScanSpec(views=1))
    assert np.array_equal(check_cloud(scan.cloud.points, "scan"), scan.cloud.points)
