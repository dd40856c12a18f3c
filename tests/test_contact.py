from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.contact import (
    TipShape,
    difference,
    difference_matrix,
    difference_pairs,
    extract_area,
)
from tipforge.defaults import MIN_AREA_POINTS
from tipforge.errors import ContactAreaError, GeometryError
from tipforge.sampling import sample_surface


def plane(z: float, n: int, rng) -> np.ndarray:
    xy = rng.uniform(-0.01, 0.01, size=(n, 2))
    return np.column_stack([xy, np.full(n, z)])


def brute_force_gamma(a: np.ndarray, b: np.ndarray) -> float:
    """Independent reference: full distance matrix, eq. 3, tie in size averaged."""
    def directed(s, t):
        d = np.linalg.norm(s[:, None, :] - t[None, :, :], axis=2)
        return np.mean((s[:, 2] - t[np.argmin(d, axis=1), 2]) ** 2)

    if len(a) < len(b):
        return directed(a, b)
    if len(b) < len(a):
        return directed(b, a)
    return 0.5 * (directed(a, b) + directed(b, a))


def test_gamma_zero_for_identical_sets(rng):
    a = rng.normal(size=(100, 3))
    assert difference(a, a) == 0.0


def test_gamma_symmetric_and_order_invariant(rng):
    for na, nb in ((50, 80), (60, 60), (90, 40)):
        a, b = rng.normal(size=(na, 3)), rng.normal(size=(nb, 3))
        g = difference(a, b)
        assert g == difference(b, a)
        assert np.isclose(difference(rng.permutation(a), rng.permutation(b)), g, rtol=1e-12)


@pytest.mark.parametrize(("za", "zb"), [(0.0, 0.002), (-0.001, 0.003), (0.004, 0.004)])
def test_gamma_of_two_planes_is_squared_offset(rng, za, zb):
    assert np.isclose(difference(plane(za, 300, rng), plane(zb, 500, rng)), (za - zb) ** 2,
                      rtol=1e-12, atol=1e-20)


def test_gamma_matches_brute_force(rng):
    for _ in range(20):
        a = rng.normal(size=(rng.integers(5, 120), 3))
        b = rng.normal(size=(rng.integers(5, 120), 3))
        assert np.isclose(difference(a, b), brute_force_gamma(a, b), rtol=1e-12)


def test_difference_matrix_equals_pairwise(rng):
    areas = [rng.normal(size=(rng.integers(20, 90), 3)) for _ in range(9)]
    areas.append(areas[3].copy())  # equal sizes: the tie rule
    g = difference_matrix(areas)
    assert g.shape == (10, 10)
    assert np.array_equal(g, g.T)
    assert np.all(np.diag(g) == 0)
    for i in range(10):
        for j in range(10):
            if i != j:
                assert np.isclose(g[i, j], difference(areas[i], areas[j]), rtol=1e-12)
    rows = difference_pairs(areas, [[2, 5], [5, 2], [0, 0]])
    assert np.allclose(rows, [g[2, 5], g[2, 5], 0.0], rtol=1e-12)


def test_difference_matrix_of_one_and_none():
    assert difference_matrix([]).shape == (0, 0)
    assert np.array_equal(difference_matrix([np.zeros((3, 3))]), np.zeros((1, 1)))


def test_gamma_bad_input():
    with pytest.raises(GeometryError, match=r"shape \(n, 3\), got \(4, 2\)"):
        difference(np.zeros((4, 2)), np.zeros((4, 3)))
    with pytest.raises(GeometryError, match="non-empty"):
        difference(np.zeros((0, 3)), np.zeros((4, 3)))
    with pytest.raises(GeometryError, match="finite"):
        difference(np.full((4, 3), np.nan), np.zeros((4, 3)))


def test_extract_area_on_flat_face_is_flat_and_in_box():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    cloud = sample_surface(box, 1e6, rng=0)
    tip = TipShape()
    area = extract_area(cloud.points, cloud.normals, [0, 0, 0.025], [0, 0, 1], [1, 0, 0], tip)
    assert np.all(tip.contains(area.points))
    assert np.allclose(area.points[:, 2], 0.0, atol=1e-12)
    # about density × w × l points
    assert 0.8 * 400 < len(area) < 1.2 * 400


def test_edge_area_is_a_ridge():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    cloud = sample_surface(box, 1e6, rng=0)
    area = extract_area(cloud.points, cloud.normals, [0.02, 0.02, 0], [1, 1, 0], [0, 0, 1],
                        TipShape())
    p = area.points
    assert np.allclose(p[:, 2], np.abs(p[:, 0]), atol=1e-12)  # z = |x| for a 90° edge


def test_facing_filter_drops_far_side_of_thin_plate():
    plate = trimesh.creation.box(extents=[0.05, 0.05, 0.002])
    cloud = sample_surface(plate, 2e6, rng=0)
    args = (cloud.points, cloud.normals, [0, 0, 0.001], [0, 0, 1], [1, 0, 0], TipShape())
    with_filter = extract_area(*args)
    without = extract_area(*args, facing=False)
    assert np.allclose(with_filter.points[:, 2], 0.0, atol=1e-12)
    assert np.any(np.isclose(without.points[:, 2], 0.002))
    assert len(without) > 1.8 * len(with_filter)


def test_too_few_points_is_a_clear_error():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    cloud = sample_surface(box, 2e4, rng=0)  # about 8 points per 20 × 20 mm
    with pytest.raises(ContactAreaError, match=f"fewer than the minimum {MIN_AREA_POINTS}"):
        extract_area(cloud.points, cloud.normals, [0, 0, 0.025], [0, 0, 1], [1, 0, 0],
                     TipShape())


def test_contact_off_the_object_has_no_points():
    box = trimesh.creation.box(extents=[0.05, 0.05, 0.05])
    cloud = sample_surface(box, 1e6, rng=0)
    with pytest.raises(ContactAreaError, match="holds 0 points"):
        extract_area(cloud.points, cloud.normals, [0, 0, 0.2], [0, 0, 1], [1, 0, 0], TipShape())


@pytest.mark.parametrize("bad", [{"width": 0}, {"length": -0.01}, {"depth": float("nan")},
                                 {"width": "wide"}])
def test_tip_shape_rejects_bad_sizes(bad):
    with pytest.raises(GeometryError, match="tip"):
        TipShape(**bad)


def test_extract_area_mismatched_normals():
    with pytest.raises(GeometryError, match="same shape"):
        extract_area(np.zeros((5, 3)), np.zeros((4, 3)), [0, 0, 0], [0, 0, 1], [1, 0, 0],
                     TipShape())


def test_difference_target_equals_difference(rng):
    from tipforge.contact import DifferenceTarget

    target = rng.normal(size=(300, 3))
    areas = [rng.normal(size=(n, 3)) for n in (40, 120, 300, 450)]  # smaller, equal, larger
    t = DifferenceTarget(target)
    assert np.array_equal(t.gammas(areas), [difference(target, a) for a in areas])
    full = t.partial_sums(areas[:2], 1) / np.array([40, 120])
    assert np.allclose(full, t.gammas(areas[:2]), rtol=1e-12)
    part = sum(t.partial_sums(areas[:2], 4, k) for k in range(4)) / np.array([40, 120])
    assert np.allclose(part, full, rtol=1e-12)
    assert np.all(t.partial_sums(areas[:2], 4) / np.array([40, 120]) <= full)


@pytest.mark.parametrize("level", [0.0, -0.0013])
def test_flat_difference_target_needs_no_query(rng, level):
    """A target with one common z (a flat fingertip) skips the nearest-neighbour query: the
    nearest point's z is that z whichever point it is, so γ is bit-for-bit difference()'s."""
    from tipforge.contact import DifferenceTarget

    xy = rng.uniform(-0.01, 0.01, size=(500, 2))
    target = np.column_stack([xy, np.full(500, level)])
    areas = [rng.normal(scale=0.004, size=(n, 3)) for n in (40, 120, 499)]
    t = DifferenceTarget(target)
    assert t.level == level

    def no_query(*args, **kwargs):
        raise AssertionError("a flat target must not query its KD-tree")

    t.tree = type("NoTree", (), {"query": no_query})()
    assert np.array_equal(t.gammas(areas), [difference(target, a) for a in areas])
    assert np.allclose(t.partial_sums(areas, 1), [np.sum((a[:, 2] - level) ** 2)
                                                  for a in areas], rtol=1e-12, atol=0)
    bumped = target.copy()
    bumped[7, 2] += 1e-12  # one point off the plane: the query is needed again
    assert DifferenceTarget(bumped).level is None


def test_the_grid_search_finds_the_kd_trees_nearest_points():
    """tipforge.heightgrid against SciPy's cKDTree on a designed fingertip's discretisation:
    the same nearest z for points near the surface, far above it, and beside the pad."""
    from scipy.spatial import cKDTree

    from tipforge import bezier
    from tipforge.fingertip import DEFAULT_RESOLUTION
    from tipforge.heightgrid import HeightGrid, grid_shape

    gen = np.random.default_rng(4)
    control = bezier.regular_control(0.02, 0.02)
    control[:, :, 2] = gen.uniform(-0.008, 0.008, size=control.shape[:2])
    pts = bezier.discretise(control, DEFAULT_RESOLUTION)
    shape = grid_shape(pts)
    assert shape == DEFAULT_RESOLUTION
    grid = HeightGrid(pts, shape)
    q = np.column_stack([gen.uniform(-0.015, 0.015, 20000), gen.uniform(-0.015, 0.015, 20000),
                         gen.uniform(-0.02, 0.02, 20000)])
    _, nn = cKDTree(pts).query(q)
    assert np.array_equal(grid.nearest_z(q), pts[nn, 2])
    assert grid_shape(gen.normal(size=(100, 3))) is None  # not a grid: the KD-tree answers
