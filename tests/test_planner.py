from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.contact import TipShape
from tipforge.fingertip import design, flat
from tipforge.frames import random_rotation
from tipforge.planner import PlannerError, PlannerParams, plan
from tipforge.shapes import build_mesh
from tipforge.training import catalog_areas

from .conftest import SHARED_MESHES, needs_shared_meshes

TIP = TipShape()
SMALL = PlannerParams(iterations=8, levels=2)


@pytest.fixture(scope="module")
def tips():
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TIP, 1e6, seed=0)
    return {
        "flat": flat(TIP),
        "groove": design([a.area.points for a in areas if a.label == "edge"], TIP),
        "cap": design([a.area.points for a in areas if a.object == "ball"], TIP),
    }


def satisfies_eq11(g, p: PlannerParams) -> bool:
    width = np.linalg.norm(g.c1 - g.c2)
    return bool(p.omega1 <= width <= p.omega2 and np.linalg.norm(g.n1 + g.n2) <= p.epsilon)


def test_flat_tips_on_a_box_take_opposite_faces(tips):
    box = trimesh.creation.box(extents=[0.05, 0.04, 0.06])
    r = plan(box, tips["flat"], tips["flat"], SMALL, rng=0)
    assert r.feasible and r.cost < 1e-20
    assert np.isclose(np.abs(r.n1).max(), 1.0) and np.allclose(r.n1, -r.n2)
    assert satisfies_eq11(r.best, SMALL)
    assert all(satisfies_eq11(g, SMALL) for g in r.top)
    assert [g.cost for g in r.top] == sorted(g.cost for g in r.top)


def test_groove_tips_take_opposite_edges_of_a_square_bar(tips):
    bar = trimesh.creation.box(extents=[0.03, 0.03, 0.12])
    p = PlannerParams(iterations=12, levels=3)
    r = plan(bar, tips["groove"], tips["groove"], p, rng=0, centres=[[0.0, 0.0, 0.001]])
    for c in (r.c1, r.c2):
        assert np.allclose(np.abs(c[:2]), 0.015, atol=1e-3), c  # on a long edge
    flat_on_edges = plan(bar, tips["flat"], tips["flat"], p, rng=0, centres=[[0, 0, 0.001]])
    assert flat_on_edges.cost < r.cost  # a flat pair prefers the flat faces ...
    assert np.isclose(np.abs(flat_on_edges.n1).max(), 1.0)  # ... and takes them


def test_caps_beat_flat_tips_on_a_sphere(tips):
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.025)
    cap = plan(sphere, tips["cap"], tips["cap"], SMALL, rng=1)
    fl = plan(sphere, tips["flat"], tips["flat"], SMALL, rng=1)
    assert cap.cost < fl.cost / 10


def test_finger_swap(tips):
    prism = trimesh.creation.cylinder(radius=0.02, height=0.08, sections=3)
    ab = plan(prism, tips["groove"], tips["flat"], SMALL, rng=0)
    ba = plan(prism, tips["flat"], tips["groove"], SMALL, rng=0)
    assert ab.cost == ba.cost and ab.swapped != ba.swapped
    assert {ab.gamma_a, ab.gamma_b} == {ba.gamma_a, ba.gamma_b}
    assert ab.cost == pytest.approx(ab.gamma_a + ab.gamma_b, rel=1e-12)


def test_rigid_motion_invariance(tips):
    # an object without symmetries: on a symmetric one, equal-cost lines at level 1 may break
    # the tie differently after rounding, and the later levels then refine different grasps
    mesh = build_mesh(load_catalog(shipped_catalog("benchmark"))["egg"])
    mesh.apply_transform(trimesh.transformations.shear_matrix(0.3, [0, 0, 1], [0, 0, 0],
                                                              [0, 1, 0]))
    centre = np.array([[0.002, -0.001, 0.001]])
    base = plan(mesh, tips["groove"], tips["flat"], SMALL, rng=3, centres=centre)
    r, d = random_rotation(4), np.array([0.1, -0.2, 0.05])
    moved = mesh.copy()
    moved.apply_transform(np.block([[r, d[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    out = plan(moved, tips["groove"], tips["flat"], SMALL, rng=3, centres=centre @ r.T + d,
               search_frame=r)
    assert out.cost == pytest.approx(base.cost, rel=1e-9, abs=1e-18)
    assert np.allclose(out.c1, r @ base.c1 + d, atol=1e-9)
    assert np.allclose(out.c2, r @ base.c2 + d, atol=1e-9)
    assert np.allclose(out.pointing, r @ base.pointing, atol=1e-9)


@pytest.mark.parametrize("name", ["tri-prism", "tube", "capsule", "drilled-block"])
def test_fast_equals_reference_on_the_benchmark(tips, name):
    mesh = build_mesh(load_catalog(shipped_catalog("benchmark"))[name])
    p = PlannerParams(iterations=6, levels=2)
    fast = plan(mesh, tips["groove"], tips["cap"], p, rng=0)
    ref = plan(mesh, tips["groove"], tips["cap"], p, rng=0, method="reference")
    assert fast.feasible == ref.feasible
    assert fast.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e-18)
    assert np.allclose(fast.c1, ref.c1) and fast.t == ref.t and fast.swapped == ref.swapped
    assert [c["scored"] for c in fast.levels] == [c["scored"] for c in ref.levels]


@needs_shared_meshes
@pytest.mark.parametrize(("path", "scale"), [("ycb/056_tennis_ball.ply", 1.0),
                                             ("other/wingnut.obj", 1.0)])
def test_fast_equals_reference_on_shared_meshes(tips, path, scale):
    mesh = trimesh.load(SHARED_MESHES / path, force="mesh")
    if max(mesh.extents) > 0.3:  # unitless models: to a 10 cm largest extent
        mesh.apply_scale(0.1 / max(mesh.extents))
    p = PlannerParams(iterations=5, levels=2)
    fast = plan(mesh, tips["cap"], tips["flat"], p, rng=0)
    ref = plan(mesh, tips["cap"], tips["flat"], p, rng=0, method="reference")
    assert fast.cost == pytest.approx(ref.cost, rel=1e-9, abs=1e-18)
    assert np.allclose(fast.c1, ref.c1)


def test_object_too_large_is_infeasible_not_an_error(tips):
    big = trimesh.creation.box(extents=[0.3, 0.3, 0.3])
    r = plan(big, tips["flat"], tips["flat"], PlannerParams(iterations=4, levels=1,
                                                            density=2e4), rng=0)
    assert not r.feasible and r.best is None and r.cost == float("inf")
    assert r.levels[0]["lines"] == 16 and r.levels[0]["feasible_lines"] == 0


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"iterations": 1}, "iterations"), ({"kappa": 0.5}, "kappa"),
    ({"omega1": 0.2, "omega2": 0.1}, "omega1"), ({"epsilon": -1}, "epsilon"),
    ({"levels": 0}, "levels"),
])
def test_bad_params(kwargs, message):
    with pytest.raises(PlannerError, match=message):
        PlannerParams(**kwargs)


def test_bad_meshes_and_tips(tips):
    with pytest.raises(ValueError, match="empty mesh"):
        plan(trimesh.Trimesh(), tips["flat"], tips["flat"])
    nan = trimesh.Trimesh(vertices=[[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], faces=[[0, 1, 2]],
                          process=False)
    with pytest.raises(ValueError, match="finite vertices"):
        plan(nan, tips["flat"], tips["flat"])
    other = flat(TipShape(0.03, 0.02, 0.025))
    with pytest.raises(PlannerError, match="same pad box"):
        plan(trimesh.creation.box(extents=[0.05] * 3), tips["flat"], other)
