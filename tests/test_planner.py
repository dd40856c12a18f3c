from __future__ import annotations

import csv
import re
from functools import partial
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from tipforge import plan_scene as S
from tipforge import planner as P
from tipforge.candidate_areas import extract_areas
from tipforge.candidates import level_lines, pointing_grid
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.clustering import cluster
from tipforge.contact import TipShape, difference_matrix, extract_area
from tipforge.errors import ContactAreaError
from tipforge.fingertip import design, flat
from tipforge.frames import random_rotation
from tipforge.gripper import GripperSpec
from tipforge.matching import costs, screen_objectives, screening_z
from tipforge.planner import PlannerError, PlannerParams, plan
from tipforge.shapes import build_mesh, build_shape
from tipforge.top_grasps import grasp_key
from tipforge.training import catalog_areas

from .conftest import SHARED_MESHES, needs_shared_meshes
from .geometry import body_holds_object, fill, winding_numbers

TIP = TipShape()
SMALL_PAPER = PlannerParams.paper(iterations=8, levels=2)
SMALL = PlannerParams(iterations=9, levels=2)


@pytest.fixture(scope="module")
def tips():
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TIP, 1e6, seed=0)
    return {
        "flat": flat(TIP),
        "groove": design([a.area.points for a in areas if a.label == "edge"], TIP),
        "cap": design([a.area.points for a in areas if a.object == "ball"], TIP),
    }


@pytest.fixture(scope="module")
def pipeline_tips():
    """The pipeline's fingertips: the shipped training catalog clustered into its K = 3."""
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TIP, 1e6, seed=0)
    labels = cluster(difference_matrix([a.area for a in areas]), 3).labels
    out = {"flat": flat(TIP)}
    for c, name in enumerate(("I", "II", "III")):
        out[name] = design([a.area.points for a, lab in zip(areas, labels, strict=True)
                            if lab == c], TIP)
    return out


def benchmark_mesh(name: str) -> trimesh.Trimesh:
    return build_mesh(load_catalog(shipped_catalog("benchmark"))[name])


def satisfies_eq11(g, p: PlannerParams) -> bool:
    width = np.linalg.norm(g.c1 - g.c2)
    return bool(p.omega1 <= width <= p.omega2 and np.linalg.norm(g.n1 + g.n2) <= p.epsilon)


def same_best(a, b) -> bool:
    """Two plans found the same best grasp (objective to 1e-9, contacts, pointing, swap)."""
    if a.best is None or b.best is None:
        return a.best is None and b.best is None
    return bool(a.best.objective == pytest.approx(b.best.objective, rel=1e-9, abs=1e-18)
                and np.allclose(a.best.c1, b.best.c1) and a.best.t == b.best.t
                and a.best.swapped == b.best.swapped)


# --- the paper's mode -------------------------------------------------------------------------

def test_paper_mode_is_algorithm_2():
    p = PlannerParams.paper()
    assert p.mode == "paper" and p.gripper is None and p.centres == 1
    assert p.crossings == "outermost" and p.antipodal == "epsilon" and p.com_weight == 0
    assert PlannerParams().mode == "realistic" and PlannerParams().gripper is not None


def test_flat_tips_on_a_box_take_opposite_faces(tips):
    box = trimesh.creation.box(extents=[0.05, 0.04, 0.06])
    r = plan(box, tips["flat"], tips["flat"], SMALL_PAPER, rng=0)
    assert r.feasible and r.cost < 1e-20 and r.mode == "paper" and r.gripper is None
    assert np.isclose(np.abs(r.best.n1).max(), 1.0) and np.allclose(r.best.n1, -r.best.n2)
    assert satisfies_eq11(r.best, SMALL_PAPER)
    assert all(satisfies_eq11(g, SMALL_PAPER) for g in r.top)
    assert [g.cost for g in r.top] == sorted(g.cost for g in r.top)


def test_groove_tips_take_opposite_edges_of_a_square_bar(tips):
    """With the pads square to the grasp line, a groove fits an edge where the line runs along
    the edge's bisector: an odd grid has the diagonal (α = -45°) on it (at 12, an even grid,
    the line is 2° off it and the contacts 1 mm from the edges)."""
    bar = trimesh.creation.box(extents=[0.03, 0.03, 0.12])
    p = PlannerParams.paper(iterations=13, levels=3)
    r = plan(bar, tips["groove"], tips["groove"], p, rng=0, centres=[[0.0, 0.0, 0.001]])
    for c in (r.best.c1, r.best.c2):
        assert np.allclose(np.abs(c[:2]), 0.015, atol=1e-3), c  # on a long edge
    flat_on_edges = plan(bar, tips["flat"], tips["flat"], p, rng=0, centres=[[0, 0, 0.001]])
    assert flat_on_edges.cost < r.cost  # a flat pair prefers the flat faces ...
    assert np.isclose(np.abs(flat_on_edges.best.n1).max(), 1.0)  # ... and takes them


@pytest.mark.parametrize("params", [SMALL_PAPER, SMALL], ids=["paper", "realistic"])
def test_caps_beat_flat_tips_on_a_sphere(tips, params):
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.025)
    cap = plan(sphere, tips["cap"], tips["cap"], params, rng=1)
    fl = plan(sphere, tips["flat"], tips["flat"], params, rng=1)
    assert cap.cost < fl.cost / 10


@pytest.mark.parametrize("params", [SMALL_PAPER, SMALL], ids=["paper", "realistic"])
def test_finger_swap(tips, params):
    prism = trimesh.creation.cylinder(radius=0.02, height=0.08, sections=3)
    ab = plan(prism, tips["groove"], tips["flat"], params, rng=0).best
    ba = plan(prism, tips["flat"], tips["groove"], params, rng=0).best
    assert ab.cost == ba.cost and ab.swapped != ba.swapped
    assert {ab.gamma_a, ab.gamma_b} == {ba.gamma_a, ba.gamma_b}
    assert ab.cost == pytest.approx(ab.gamma_a + ab.gamma_b, rel=1e-12)
    assert ab.objective == pytest.approx(ba.objective, rel=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize("params", [SMALL_PAPER, SMALL], ids=["paper", "realistic"])
def test_rigid_motion_invariance(tips, params):
    # an object without symmetries: on a symmetric one, equal-cost lines at level 1 may break
    # the tie differently after rounding, and the later levels then refine different grasps
    mesh = benchmark_mesh("egg")
    mesh.apply_transform(trimesh.transformations.shear_matrix(0.3, [0, 0, 1], [0, 0, 0],
                                                              [0, 1, 0]))
    centre = np.array([[0.002, -0.001, 0.001]])
    base = plan(mesh, tips["groove"], tips["flat"], params, rng=3, centres=centre).best
    r, d = random_rotation(4), np.array([0.1, -0.2, 0.05])
    moved = mesh.copy()
    moved.apply_transform(np.block([[r, d[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]]))
    out = plan(moved, tips["groove"], tips["flat"], params, rng=3, centres=centre @ r.T + d,
               search_frame=r).best
    assert out.cost == pytest.approx(base.cost, rel=1e-9, abs=1e-18)
    assert out.com_distance == pytest.approx(base.com_distance, rel=1e-6, abs=1e-9)
    assert np.allclose(out.c1, r @ base.c1 + d, atol=1e-9)
    assert np.allclose(out.c2, r @ base.c2 + d, atol=1e-9)
    assert np.allclose(out.pointing, r @ base.pointing, atol=1e-9)


# --- methods: exact = reference, screened judged by outcome -----------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("name", ["tri-prism", "tube", "capsule", "drilled-block"])
def test_exact_equals_reference_on_the_benchmark_paper_mode(tips, name):
    mesh = benchmark_mesh(name)
    p = PlannerParams.paper(iterations=6, levels=2)
    exact = plan(mesh, tips["groove"], tips["cap"], p, rng=0, method="exact")
    ref = plan(mesh, tips["groove"], tips["cap"], p, rng=0, method="reference")
    assert exact.feasible == ref.feasible and same_best(exact, ref)
    assert [c["scored"] for c in exact.levels] == [c["scored"] for c in ref.levels]
    assert [c["evaluated"] for c in exact.levels] == [c["evaluated"] for c in ref.levels]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ring", "cone", "l-bracket"])
def test_exact_equals_reference_in_the_realistic_mode(tips, name):
    mesh = benchmark_mesh(name)
    p = PlannerParams(iterations=8, levels=2, centres=3)
    exact = plan(mesh, tips["groove"], tips["cap"], p, rng=0, method="exact")
    ref = plan(mesh, tips["groove"], tips["cap"], p, rng=0, method="reference")
    assert exact.feasible and ref.feasible and same_best(exact, ref)
    assert exact.best.collision_free and ref.best.collision_free
    assert [c["scored"] for c in exact.levels] == [c["scored"] for c in ref.levels]
    assert np.array_equal(exact.searched_centres, ref.searched_centres)


@pytest.mark.slow
@needs_shared_meshes
@pytest.mark.parametrize(("path", "scale"), [("ycb/056_tennis_ball.ply", 1.0),
                                             ("other/wingnut.obj", 1.0)])
def test_exact_equals_reference_on_shared_meshes(tips, path, scale):
    mesh = trimesh.load(SHARED_MESHES / path, force="mesh")
    if max(mesh.extents) > 0.3:  # unitless models: to a 10 cm largest extent
        mesh.apply_scale(0.1 / max(mesh.extents))
    p = PlannerParams.paper(iterations=5, levels=2)
    exact = plan(mesh, tips["cap"], tips["flat"], p, rng=0, method="exact")
    ref = plan(mesh, tips["cap"], tips["flat"], p, rng=0, method="reference")
    assert same_best(exact, ref)


BENCHMARK = ["hex-prism", "tri-prism", "tube", "l-bracket", "capsule", "drilled-block",
             "stepped-shaft", "egg"]


@pytest.mark.slow
@pytest.mark.parametrize("name", BENCHMARK)
def test_screened_cannot_beat_the_exhaustive_search_of_its_grid(tips, name):
    # one level from one centre: both methods search the same grid, and the exact method
    # returns its minimum
    mesh = benchmark_mesh(name)
    for p in (PlannerParams.paper(iterations=10, levels=1),
              PlannerParams(iterations=10, levels=1)):
        for a, b in (("groove", "cap"), ("cap", "cap"), ("groove", "flat")):
            exact = plan(mesh, tips[a], tips[b], p, rng=0, method="exact", centres=[[0, 0, 0]])
            screened = plan(mesh, tips[a], tips[b], p, rng=0, centres=[[0, 0, 0]])
            assert screened.feasible == exact.feasible
            if exact.feasible:
                assert screened.best.objective >= exact.best.objective * (1 - 1e-12)
                assert screened.method == "screened" and exact.method == "exact"


@pytest.mark.slow
def test_screened_quality_on_the_shipped_benchmark(tips):
    """The default method against the exhaustive one over L = 3 levels (the paper's mode, where
    both follow one centre): within 2 % of the exact best on 95 % of the rows, never worse than
    10 %."""
    p = PlannerParams.paper(iterations=9, levels=3)
    ratios = []
    for name in BENCHMARK:
        mesh = benchmark_mesh(name)
        for a, b in (("groove", "cap"), ("cap", "cap")):
            exact = plan(mesh, tips[a], tips[b], p, rng=0, method="exact")
            screened = plan(mesh, tips[a], tips[b], p, rng=0)
            assert screened.feasible == exact.feasible
            if exact.feasible:
                ratios.append(screened.cost / exact.cost)
    ratios = np.array(ratios)
    assert len(ratios) >= 10
    assert np.mean(ratios <= 1.02) >= 0.95 and ratios.max() <= 1.10, ratios


def _level_of(scene, iterations: int):
    grid = np.linspace(-np.pi / 2, np.pi / 2, iterations)
    centre = P.Centre(point=scene.cloud.points.mean(axis=0), frame=scene.frame)
    level, _ = S.cast_level(scene, centre, grid, grid, pointing_grid(0.0, np.pi, iterations))
    return level


@pytest.mark.slow
def test_the_exact_rerank_recovers_what_the_screen_alone_misranks(tips):
    """On some level of the benchmark the screening γ puts another candidate ahead of the exact
    best; the re-scoring still returns the exact best of the grid."""
    from tipforge.matching import _areas_of, _gammas, _scored, score_screened

    p = PlannerParams.paper(iterations=12, levels=1)
    misranked = 0
    for name in BENCHMARK:
        scene = S.prepare(benchmark_mesh(name), tips["cap"], tips["groove"], p,
                           np.random.default_rng(0), None)
        level = _level_of(scene, p.iterations)
        m = scene.matching
        areas = extract_areas(m.cloud, m.tree, level.pairs, level.pointing, m.tip,
                              screen=partial(screening_z, m.tips), targets=2)
        scored = _scored(areas, m.min_points, S.new_counts())
        if len(scored.index) == 0:
            continue
        penalty = np.zeros(len(level.pairs))
        screen = screen_objectives(m, areas, scored, level, penalty)
        exact = costs(_gammas(m, *_areas_of(areas, scored.index, len(level.ts))))
        found = score_screened(m, level, penalty, None, np.inf, S.new_counts())
        assert found.objective[found.best] == pytest.approx(exact.min(), rel=1e-12)
        misranked += int(np.argmin(screen) != np.argmin(exact))
    assert misranked >= 1  # the screen alone would have returned another grasp


def test_the_grid_samples_each_line_and_pointing_once():
    it = 9
    grid = np.linspace(-np.pi / 2, np.pi / 2, it)
    lines = level_lines(np.eye(3), grid, grid)
    assert len(lines) == it * it - 2 * (it - 1)  # the two pole rows are one line each
    poles = np.flatnonzero(np.isclose(np.abs(lines.d[:, 2]), 1.0))
    assert len(poles) == 2
    for t_star, n in ((0.0, 16), (0.7, 9)):
        ts = pointing_grid(t_star, np.pi, n)
        angles = np.round(np.mod(ts, 2 * np.pi), 12)
        assert len(set(angles)) == n  # half-open: no pointing twice
        assert np.isclose(ts, t_star).any()
        assert np.allclose(np.diff(ts), 2 * np.pi / n)
    narrow = pointing_grid(0.3, np.pi / 2, 5)  # finer levels keep Algorithm 2's closed range
    assert np.allclose(narrow, np.linspace(0.3 - np.pi / 2, 0.3 + np.pi / 2, 5))


def test_batched_areas_are_extract_area(tips):
    """The batched extraction gives extract_area's point sets, in the cloud's order."""
    p = PlannerParams.paper(iterations=6, levels=1)
    scene = S.prepare(benchmark_mesh("drilled-block"), tips["flat"], tips["flat"], p,
                       np.random.default_rng(1), None)
    level = _level_of(scene, 6)
    areas = extract_areas(scene.cloud, scene.tree, level.pairs, level.pointing, scene.matching.tip)
    checked = 0
    for i in range(len(level.pairs)):
        for q in range(len(level.ts)):
            c1, c2 = level.pairs.c1[i], level.pairs.c2[i]
            for side, c, away in ((0, c1, c1 - c2), (1, c2, c2 - c1)):  # the fingers' frames
                try:
                    ref = extract_area(scene.cloud.points, scene.cloud.normals, c, away,
                                       level.pointing[i, q], scene.matching.tip, min_points=0)
                except ContactAreaError:
                    continue
                got = areas.area(2 * i + side, q)
                assert got.shape == ref.points.shape
                assert np.allclose(got, ref.points, rtol=0, atol=1e-15)
                checked += 1
    assert checked > 50


# --- the realistic mode: grasps a gripper can execute -----------------------------------------

def bowl() -> trimesh.Trimesh:
    """A thin-walled flared bowl like YCB's 024_bowl: a conical shell (rim radius 70 mm, 50 mm
    deep, walls 2 mm thick along their normal, an 18 mm hole at the bottom)."""
    slope = np.arctan2(0.07, 0.06)  # the cone's half-angle
    cone = {"type": "cone", "radius": 0.07, "height": 0.06, "sections": 96,
            "rotate": {"axis": [1, 0, 0], "degrees": 180}}
    inner = {**cone, "translate": [0.0, 0.0, 0.002 / np.sin(slope)]}
    return build_shape({"type": "intersection", "parts": [
        {"type": "difference", "parts": [cone, inner]},
        {"type": "box", "extents": [0.2, 0.2, 0.05], "translate": [0.0, 0.0, -0.025]}]})


def check_bodies(mesh: trimesh.Trimesh, grasp, spec: GripperSpec) -> None:
    """The grasp's rigid bodies hold nothing of the object beyond the tolerance, by the
    triangles' overlap with each shrunk body and a winding number (independent of the
    planner's distance queries: tests/geometry.py), and its opening is in range."""
    lo, hi = spec.opening_limits()
    assert lo - 1e-12 <= grasp.opening <= hi + 1e-12
    assert grasp.collision_free and grasp.clearance >= -spec.tolerance - 1e-12
    for body in spec.bodies(grasp):
        assert not body_holds_object(mesh, body, spec.tolerance), "a body holds the object"


@pytest.mark.slow
def test_the_ring_from_a_centre_off_its_mid_plane(tips):
    """The paper's planner through a centre 4.5 mm off the torus's mid-plane finds nothing; the
    realistic planner grasps the ring across its tube."""
    ring = benchmark_mesh("ring")
    paper = plan(ring, tips["flat"], tips["flat"], PlannerParams.paper(iterations=9), rng=0,
                 centres=[[0.0, 0.0, 0.0045]])
    assert not paper.feasible and paper.levels[0]["feasible_lines"] == 0
    real = plan(ring, tips["flat"], tips["flat"], PlannerParams(iterations=9), rng=0)
    assert real.feasible
    check_bodies(ring, real.best, PlannerParams().gripper)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize(("name", "tip"), [("cone", "groove"), ("bowl", "flat")])
def test_cone_and_thin_walled_bowl(tips, name, tip, seed):
    """What the planner guarantees, for every seed: a grasp on the bowl's wall exists (a stock
    gripper pinches it), so the search finds one, widening when its first level finds none (on
    a thin wall the window of approach directions is narrow: at the locked versions seed 0's
    first level has every one of its 333 candidates collide)."""
    # on the inside of a curved thin wall a groove's rigid base, 1.7 mm behind its contact,
    # meets the wall: the bowl is pinched with flat pads, as a stock gripper would
    mesh = bowl() if name == "bowl" else benchmark_mesh("cone")
    r = plan(mesh, tips["flat"], tips[tip], PlannerParams(iterations=9), rng=seed)
    assert r.feasible, (r.levels, r.note)
    spec = PlannerParams().gripper
    check_bodies(mesh, r.best, spec)
    if name == "bowl":
        # the fingers pinch the wall: the contacts are the wall's two sides (2 mm thick along
        # its normal; a line through it within the friction cone crosses at most 2 / cos 26.6°
        # = 2.24 mm of it)
        assert np.linalg.norm(r.best.c1 - r.best.c2) < 0.003
    assert (r.widened > 0) == ("widening" in r.note)


@pytest.mark.slow
def test_a_search_whose_first_level_all_collides_widens_until_it_finds_the_grasp(tips):
    """The bowl with flat pads: for a seed whose first level finds no candidate the gripper can
    execute (without widening the plan is infeasible, every scored candidate rejected), the
    default search widens and finds a grasp; a search that may not widen says why it has none."""
    narrow = PlannerParams(iterations=9, widen=0)
    for seed in (8, *range(8), 9):  # seed 8 at these versions: the search of 0-7 cost 11 s
        r = plan(bowl(), tips["flat"], tips["flat"], narrow, rng=seed)
        if not r.feasible:
            break
    else:
        pytest.skip("no seed in 0-9 whose first level all collides at these versions")
    assert r.levels[0]["scored"] > 0 and r.levels[0]["rejected"] == r.levels[0]["scored"]
    assert "collide" in r.note and "no widening" in r.note
    wide = plan(bowl(), tips["flat"], tips["flat"], PlannerParams(iterations=9), rng=seed)
    assert wide.feasible and wide.widened >= 1 and "widening" in wide.note
    check_bodies(bowl(), wide.best, PlannerParams().gripper)


def test_a_search_with_no_feasible_pair_says_so(tips):
    """A sphere wider than the gripper opens: no line gives a pair that fits, widening or not."""
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.06)
    r = plan(ball, tips["flat"], tips["flat"], PlannerParams(iterations=5, levels=1), rng=0)
    assert not r.feasible and r.levels[0]["feasible_lines"] == 0
    assert r.widened == 2 and "no contact pair passed the feasibility tests" in r.note


def test_the_paper_mode_misses_the_bowl(tips):
    r = plan(bowl(), tips["flat"], tips["flat"], PlannerParams.paper(iterations=9), rng=0)
    assert not r.feasible


@pytest.mark.slow
def test_a_grasp_with_the_palm_through_the_object_is_refused(tips):
    """A tall block grasped across near its middle with the fingers pointing along its length:
    the palm would be inside the block, so the check refuses it; the planner finds another."""
    from tipforge.collision import ObjectDistance
    from tipforge.gripper import collision_free

    block = trimesh.creation.box(extents=[0.03, 0.03, 0.2])
    spec = GripperSpec()
    scene = S.prepare(block, tips["flat"], tips["flat"], PlannerParams(), np.random.default_rng(0),
                       None)
    obj = ObjectDistance(scene.rays, True)
    c1, c2 = np.array([[0.015, 0, 0]]), np.array([[-0.015, 0, 0]])
    down = collision_free(spec, obj, c1, c2, np.array([[0, 0, -1.0]]), np.array([0.003]),
                          np.array([0.003]), TIP)
    side = collision_free(spec, obj, c1, c2, np.array([[0, 1.0, 0]]), np.array([0.003]),
                          np.array([0.003]), TIP)
    assert not down.free[0] and side.free[0]
    # the refusal is right: the palm at that pose holds the block
    g = P.Grasp(cost=0, objective=0, alpha=0, beta=0, t=0, c1=c1[0], c2=c2[0], n1=np.array(
        [1.0, 0, 0]), n2=np.array([-1.0, 0, 0]), pointing=np.array([0, 0, -1.0]), swapped=False,
        gamma_a=0, gamma_b=0, centre=np.zeros(3), com_distance=0, opening=0.048,
        opening_margin=0.01, standoff1=0.003, standoff2=0.003, tip=TIP)
    palm = spec.bodies(g)[-1]
    assert winding_numbers(block, fill(palm, spec.tolerance, 0.004)).max() > 0.5
    r = plan(block, tips["flat"], tips["flat"], PlannerParams(iterations=9), rng=0)
    assert r.feasible
    check_bodies(block, r.best, spec)


@pytest.mark.parametrize("params", [PlannerParams.paper(iterations=4, levels=1, density=2e4),
                                    PlannerParams(iterations=4, levels=1, density=2e4)],
                         ids=["paper", "realistic"])
def test_object_too_large_is_infeasible_with_counts(tips, params):
    big = trimesh.creation.box(extents=[0.3, 0.3, 0.3])
    r = plan(big, tips["flat"], tips["flat"], params, rng=0)
    assert not r.feasible and r.best is None and r.cost == float("inf")
    assert r.levels[0]["lines"] > 0 and r.levels[0]["feasible_lines"] == 0


def test_the_centre_of_mass_term_prefers_grasps_near_it(tips):
    """A long bar: flat pads match equally well anywhere along it; the grasp axis passes
    near the centre of mass, and without the term it need not."""
    bar = trimesh.creation.box(extents=[0.03, 0.03, 0.16])
    bar.apply_translation([0, 0, 0.03])  # the centre of mass is not at the origin
    centres = [[0.0, 0.0, -0.03], [0.0, 0.0, 0.03]]
    near = plan(bar, tips["flat"], tips["flat"], PlannerParams(iterations=9), rng=0,
                centres=centres)
    free = plan(bar, tips["flat"], tips["flat"], PlannerParams(iterations=9, com_weight=0.0),
                rng=0, centres=centres)
    assert near.best.com_distance < 0.005
    assert near.best.com_distance <= free.best.com_distance
    assert near.best.objective == pytest.approx(
        near.best.cost + PlannerParams().com_weight * near.best.com_distance ** 2)


@pytest.mark.slow
def test_flat_pads_on_a_box_with_baxters_gripper_take_the_central_grasp():
    """The simplest case, with the gripper: flat pads (20 × 30 mm) on a 50 × 70 × 120 mm box
    go through its centre of mass (every face matches a flat pad, so the centre-of-mass term
    decides), for every seed and grid, and the model holds the closed forms there: 2 μ F along
    the face, 2 F along the closing axis. Baxter's gripper clears such a box only within a few
    degrees of its faces' axes; with nine pointings over level 1's turn it executed nothing
    through the centre and the plans went 35-40 mm off it (holding 3.3 N along the pointing
    instead of 20 N): level 1's pointings are now a multiple of four
    (:func:`tipforge.plan_scene.level_grid`). Ten plans (seeds 0-4 at two grids, ~40 s): the
    loss depended on the seed's medial centres and on the grid, which no single plan shows."""
    from tipforge.stability import StabilityParams, pull_test

    tip = TipShape(width=0.02, length=0.03, depth=0.02)
    pad = flat(tip)
    box = trimesh.creation.box(extents=[0.05, 0.07, 0.12])
    plans = {}
    for iterations in (9, 16):
        for seed in range(5):
            r = plan(box, pad, pad, PlannerParams(iterations=iterations), rng=seed)
            assert r.best is not None and r.best.collision_free, (iterations, seed)
            assert r.best.com_distance < 0.002, (iterations, seed, r.best.com_distance)
            plans[iterations, seed] = r.best
    # an odd grid has the faces' normals on it (an even one is off them by a degree or two,
    # and the pads square to that line meet the faces by an edge)
    sp = StabilityParams()
    held = pull_test(box, plans[9, 0], pad, pad, sp)
    for d in ("+X", "-X", "+Y", "-Y"):
        assert held.force[d] == pytest.approx(2 * sp.mu * sp.grip_force, rel=0.05)
    for d in ("+Z", "-Z"):
        assert held.force[d] == pytest.approx(2 * sp.grip_force, rel=0.05)


BENCHMARK_OBJECTS = {o.name: o for o in load_catalog(shipped_catalog("benchmark")).objects}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(BENCHMARK_OBJECTS))  # one per object: workers balance
def test_every_benchmark_object_gets_a_collision_free_grasp_with_every_pair(pipeline_tips, name):
    """The realistic planner on each shipped benchmark object with every pair of the
    pipeline's fingertips: a grasp, and none of its returned grasps puts a gripper body into
    the object (the exact check of tests/geometry.py). Whole-benchmark coverage: a regression
    on one object shows only here."""
    names = ["I", "II", "III"]
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i:]] + [("flat", "flat")]
    spec = PlannerParams().gripper
    p = PlannerParams(iterations=9)
    mesh = build_mesh(BENCHMARK_OBJECTS[name])
    for a, b in pairs:
        r = plan(mesh, pipeline_tips[a], pipeline_tips[b], p, rng=0)
        assert r.feasible, (name, a, b, r.levels)
        for g in (r.best, *r.top):
            check_bodies(mesh, g, spec)


def shared_meshes() -> list[tuple[str, float]]:
    """(path under the shared meshes, scale) of each shared mesh; none where they are absent."""
    if not (SHARED_MESHES / "catalog.csv").is_file():
        return []
    rows = list(csv.DictReader(open(SHARED_MESHES / "catalog.csv")))
    out = []
    for row in rows:
        scale = float(re.search(r"scale=([0-9.]+)", row["scale_note"]).group(1))
        folder = "ycb" if row["name"][0].isdigit() else "other"
        path = next(p for p in (SHARED_MESHES / folder).glob(f"{row['name']}.*")
                    if not p.name.endswith(".md"))
        out.append((str(path.relative_to(SHARED_MESHES)), scale))
    return out


@pytest.mark.slow
@needs_shared_meshes
@pytest.mark.parametrize(("path", "scale"), shared_meshes() or [("absent", 1.0)],
                         ids=lambda v: Path(v).stem if isinstance(v, str) else None)
def test_every_shared_mesh_that_fits_gets_a_collision_free_grasp(pipeline_tips, path, scale):
    spec = PlannerParams().gripper
    p = PlannerParams(iterations=9)
    mesh = trimesh.load(SHARED_MESHES / path, force="mesh")
    mesh.apply_scale(scale)
    for a, b in (("flat", "flat"), ("I", "III")):
        r = plan(mesh, pipeline_tips[a], pipeline_tips[b], p, rng=0)
        assert r.feasible, (path, a, b, r.levels)
        check_bodies(mesh, r.best, spec)


def test_a_scan_with_a_hole(tips):
    """On a mesh that is not closed the check certifies that no triangle lies inside a body: a
    finger may pass through the hole (as through a real object's opening), not through a face."""
    from tipforge.collision import ObjectDistance, boxes_free
    from tipforge.rays import RayScene

    box = trimesh.creation.box(extents=[0.06, 0.06, 0.06])
    top = np.flatnonzero(box.face_normals[:, 2] > 0.5)
    open_box = trimesh.Trimesh(box.vertices, np.delete(box.faces, top, axis=0), process=False)
    assert not open_box.is_watertight
    obj = ObjectDistance(RayScene(open_box), watertight=False)
    rot = np.eye(3)[None]
    # a 10 × 10 mm finger poking down through the missing top face into the box, clear of
    # the walls, and the same finger through a side wall
    through_hole = boxes_free(obj, np.array([[0.0, 0.0, 0.04]]), rot,
                              np.array([[0.005, 0.005, 0.03]]), 0.001)
    through_wall = boxes_free(obj, np.array([[0.04, 0.0, 0.0]]), rot,
                              np.array([[0.03, 0.005, 0.005]]), 0.001)
    assert through_hole[0][0] and not through_wall[0][0]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"iterations": 1}, "iterations"), ({"kappa": 0.5}, "kappa"),
    ({"omega1": 0.2, "omega2": 0.1}, "omega1"), ({"epsilon": -1}, "epsilon"),
    ({"levels": 0}, "levels"), ({"crossings": "all"}, "crossings"), ({"mu": -1}, "mu"),
    ({"centre_mode": "random"}, "centre_mode"), ({"refine_centres": 0}, "refine_centres"),
    ({"gripper": "baxter"}, "gripper"),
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


def test_the_compiled_sweep_equals_the_numpy_loop(tips):
    """tipforge.sweep_kernel against extract_areas' numpy loop on a level of the egg with a
    designed and a flat tip: the same areas, counts and screening sums."""
    mesh = benchmark_mesh("egg")
    scene = S.prepare(mesh, tips["groove"], tips["flat"], SMALL, np.random.default_rng(1),
                       None)
    centre = P.Centre(point=scene.com, frame=scene.frame)
    level, _ = S.cast_level(scene, centre, *S.level_grid(SMALL, (0.0, 0.0, 0.0), 0, 7))
    m = scene.matching
    assert len(level.pairs) > 10
    args = (m.cloud, m.tree, level.pairs, level.pointing, m.tip)
    fast = extract_areas(*args, screen=m.screen, targets=2)
    slow = extract_areas(*args, screen=m.screen, targets=2, compiled=False)
    assert np.array_equal(fast.inside, slow.inside) and np.array_equal(fast.counts, slow.counts)
    for a, b in zip(fast.screen, slow.screen, strict=True):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-18)
    plain = extract_areas(*args)
    assert np.array_equal(plain.inside, fast.inside) and plain.screen == ()


@pytest.mark.slow
def test_a_refused_best_gives_way_to_the_next_grasp_and_all_refused_is_infeasible(tips):
    """The planner's accept test (the evaluate stage passes the stability model's rest pose):
    a best grasp it refuses gives way to the next grasp it accepts, the note says so; refusing
    every grasp leaves no grasp, and the note says why."""
    box = trimesh.creation.box(extents=[0.04, 0.05, 0.06])
    plain = plan(box, tips["flat"], tips["flat"], SMALL, rng=0)
    first = grasp_key(plain.best)

    def all_but_the_first(grasps):
        return [grasp_key(g) != first for g in grasps]

    r = plan(box, tips["flat"], tips["flat"], SMALL, rng=0, accept=all_but_the_first)
    assert r.feasible and grasp_key(r.best) != first
    assert r.best.objective >= plain.best.objective
    assert all(grasp_key(g) != first for g in r.top) and "not held at rest" in r.note
    asked: list = []

    def refuse_all(grasps):
        asked.extend(grasps)
        return [False] * len(grasps)

    none = plan(box, tips["flat"], tips["flat"], PlannerParams(iterations=5, levels=2), rng=0,
                accept=refuse_all)
    assert not none.feasible and "no grasp the pads hold at rest" in none.note
    assert f"none either in {P.HELD_ROUNDS} searches past their places" in none.note
    assert len({grasp_key(g) for g in asked}) == len(asked)  # none asked twice


@pytest.mark.slow
def test_a_search_past_refused_places_returns_a_grasp_away_from_them(tips):
    """Once the accept test has refused every grasp found, the planner searches again with
    each refused grasp's neighbourhood taken: the same search that returned a refused place
    now returns a grasp the gripper executes, farther than distinct_distance from each."""
    box = trimesh.creation.box(extents=[0.03, 0.12, 0.12])  # one face pair fits the gripper
    plain = plan(box, tips["flat"], tips["flat"], SMALL, rng=0)
    refused = list(plain.top)
    assert len(refused) >= 2

    def searched(excluded):  # as plan(rng=0) draws: one generator for the scene and centres
        gen = np.random.default_rng(0)
        scene = S.prepare(box, tips["flat"], tips["flat"], SMALL, gen, None,
                          lambda grasps: [True] * len(grasps))
        scene.unheld.extend(refused)
        counts = [P.new_counts() for _ in range(SMALL.levels)]
        if excluded:
            return P._held_elsewhere(scene, "screened", None, gen, counts)
        found = P._centres_searched(scene, "screened", None, gen, counts)[1]
        return P._merged(found, SMALL.levels)[0], found, 0

    def near(g):
        return S.near_grasps(refused, g.c1[None], g.c2[None], SMALL.distinct_distance)[0]

    again, _, _ = searched(False)
    assert near(again)  # the same search without the exclusion: a refused place again
    best, made, rounds = searched(True)
    assert best is not None and 1 <= rounds <= P.HELD_ROUNDS and made
    assert best.collision_free and not near(best)
    # the searches themselves moved off the refused places (not only the asking after them)
    own = [f.best for f in made if f.best is not None]
    assert own and not any(near(g) for g in own)


def test_near_grasps_equals_the_pairwise_distances():
    """near_grasps against a loop over every (candidate, grasp), either finger order."""
    rng = np.random.default_rng(3)
    grasps = [SimpleNamespace(c1=rng.uniform(-0.02, 0.02, 3), c2=rng.uniform(-0.02, 0.02, 3))
              for _ in range(7)]  # near_grasps reads the contacts only
    c1, c2 = rng.uniform(-0.02, 0.02, (200, 3)), rng.uniform(-0.02, 0.02, (200, 3))
    fast = S.near_grasps(grasps, c1, c2, 0.01)
    slow = [any(min(max(np.linalg.norm(a - g.c1), np.linalg.norm(b - g.c2)),
                    max(np.linalg.norm(a - g.c2), np.linalg.norm(b - g.c1))) < 0.01
                for g in grasps) for a, b in zip(c1, c2, strict=True)]
    assert fast.tolist() == slow and 0 < sum(slow) < len(slow)


def test_the_stability_models_rest_pose_as_the_planners_accept_test(tips):
    """With tipforge.stability.Holding, the returned grasp is one the model settles."""
    from tipforge.stability import Holding, StabilityParams, pull_test

    mesh = benchmark_mesh("hex-prism")
    tip_a, tip_b = tips["groove"], tips["flat"]
    r = plan(mesh, tip_a, tip_b, SMALL, rng=2, accept=Holding(mesh, tip_a, tip_b, rng=5))
    assert r.feasible
    assert pull_test(mesh, r.best, tip_a, tip_b, StabilityParams(), rng=5).equilibrium
