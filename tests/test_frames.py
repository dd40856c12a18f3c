from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.contact import TipShape, extract_area
from tipforge.errors import GeometryError
from tipforge.frames import contact_frame, contact_frames, random_rotation, rotation_about
from tipforge.sampling import sample_surface


def test_frame_is_orthonormal_right_handed_with_z_into_object(rng):
    for _ in range(200):
        n, t = rng.normal(size=3), rng.normal(size=3)
        r = contact_frame(n, t)
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.isclose(np.linalg.det(r), 1.0, atol=1e-12)
        assert np.allclose(r[:, 2], -n / np.linalg.norm(n), atol=1e-12)
        # Y^F is the pointing direction made orthogonal: it lies in span(t, n), towards t.
        assert np.dot(r[:, 1], t) > 0
        assert abs(np.dot(np.cross(t, n), r[:, 1])) < 1e-12


def test_frame_known_value():
    r = contact_frame([0, 0, 1], [0, 1, 0])
    assert np.allclose(r, [[-1, 0, 0], [0, 1, 0], [0, 0, -1]])


def test_vectorised_frames_equal_single(rng):
    n, t = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    many = contact_frames(n, t)
    for k in range(50):
        assert np.allclose(many[k], contact_frame(n[k], t[k]), atol=1e-15)


@pytest.mark.parametrize(
    ("normal", "pointing", "message"),
    [
        ([0, 0, 0], [1, 0, 0], "non-zero normal"),
        ([0, 0, 1], [0, 0, 0], "non-zero pointing"),
        ([0, 0, 1], [0, 0, -2], "not parallel"),
        ([0, 0, 1], [1e-9, 0, 1], "not parallel"),
        ([0, np.nan, 1], [1, 0, 0], "finite normal"),
        ([0, 1], [1, 0, 0], r"shape \(3,\), got \(2,\)"),
    ],
)
def test_frame_bad_input(normal, pointing, message):
    with pytest.raises(GeometryError, match=message):
        contact_frame(normal, pointing)


def test_rotation_about_is_rotation():
    r = rotation_about([0, 0, 1], np.pi / 2)
    assert np.allclose(r @ [1, 0, 0], [0, 1, 0])
    assert np.isclose(np.linalg.det(random_rotation(3)), 1.0)


def test_extracted_area_invariant_to_rigid_motion(rng):
    mesh = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    cloud = sample_surface(mesh, 1e6, rng=1)
    tip = TipShape()
    c, n, t = np.array([0.02, 0.02, 0.0]), np.array([1.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    base = extract_area(cloud.points, cloud.normals, c, n, t, tip)
    for seed in range(5):
        r = random_rotation(seed)
        d = rng.normal(size=3)
        moved = extract_area(cloud.points @ r.T + d, cloud.normals @ r.T, r @ c + d, r @ n,
                             r @ t, tip)
        assert np.array_equal(moved.indices, base.indices)
        assert np.allclose(moved.points, base.points, atol=1e-9)


def test_to_frame_and_back(rng):
    from tipforge.frames import from_frame, to_frame

    pts = rng.normal(size=(20, 3))
    r, c = contact_frame(rng.normal(size=3), rng.normal(size=3)), rng.normal(size=3)
    local = to_frame(pts, c, r)
    assert np.allclose(from_frame(local, c, r), pts, atol=1e-12)
    assert np.allclose(np.linalg.norm(local - local[0], axis=1),
                       np.linalg.norm(pts - pts[0], axis=1))
