"""``tipforge.plan``: the realistic planner chooses by holding (the pull model's least break
force over six directions, in one batch over a pool of distinct executable grasps), the paper's
mode by eq. 12 alone."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import tipforge
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.defaults import DYNAMOMETER_LIMIT, forces_tie
from tipforge.fingertip import TipShape, flat
from tipforge.planner import PlannerParams
from tipforge.planner import plan as plan_by_fit
from tipforge.shapes import build_mesh
from tipforge.stability import DIRECTIONS, Holding, StabilityParams, pull_test
from tipforge.top_grasps import by_holding, grasp_key

SMALL = PlannerParams(iterations=9, levels=2)
BOX_TIP = TipShape(width=0.02, length=0.03, depth=0.02)


def benchmark_mesh(name: str) -> trimesh.Trimesh:
    return build_mesh(next(o for o in load_catalog(shipped_catalog("benchmark")).objects
                           if o.name == name))


def groove_design():
    """A design on the shipped training set's edge areas (a groove)."""
    from tipforge.fingertip import design
    from tipforge.training import catalog_areas

    areas = catalog_areas(load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)
    return design([a.area.points for a in areas if a.label == "edge"], TipShape())


def test_forces_tie_is_the_verdicts_band():
    """max(1 N, 10 % of the larger), both sides of each edge."""
    assert forces_tie(10.0, 11.0) and not forces_tie(10.0, 11.2)
    assert forces_tie(0.0, 1.0) and not forces_tie(0.0, 1.01)
    assert forces_tie(30.0, 27.0) and not forces_tie(30.0, 26.9)


def test_by_holding_takes_the_best_fit_among_the_grasps_that_tie_the_most():
    """The order of the choice: of the grasps whose score ties the greatest left, the least
    objective; a grasp that holds nothing never before one that holds; scores capped."""
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class G:  # by_holding reads the objective and writes the score
        i: int
        objective: float
        holds: float | None = None

    gs = [G(0, 1.0), G(1, 0.5), G(2, 0.1), G(3, 0.0), G(4, 0.2)]
    forces = [20.0, 19.5, 12.0, 0.0, 45.0]
    out = by_holding(gs, forces)  # type: ignore[arg-type]
    # 45 N caps to 30: alone at the top; then 20 and 19.5 tie (least cost 0.5 first)
    assert [g.i for g in out] == [4, 1, 0, 2, 3]
    assert out[0].holds == DYNAMOMETER_LIMIT and out[-1].holds == 0.0
    # nothing holds: the order is by objective
    assert [g.i for g in by_holding(gs, [0.0] * 5)] == [3, 2, 4, 1, 0]  # type: ignore[arg-type]


@pytest.mark.slow
def test_the_batched_choice_equals_pulling_every_pool_member_one_by_one():
    """The pool the realistic plan scores in one batch (settle, six pulls each): every
    member's score equals pull_test's least force over the six directions on the same
    sampling (capped at the dynamometer's 30 N), and the returned grasp is the one
    by_holding picks from those one-by-one forces. A groove and a flat pad on the hex prism
    (several distinct executable grasps); ~30 s."""
    mesh = benchmark_mesh("hex-prism")
    tip_a, tip_b = groove_design(), flat(TipShape())
    model = Holding(mesh, tip_a, tip_b, StabilityParams(), 7)
    pools: list[list] = []
    scores: list[list[float]] = []

    def score(grasps):
        out = model.forces(grasps)
        pools.append(list(grasps))
        scores.append(out)
        return out

    r = plan_by_fit(mesh, tip_a, tip_b, SMALL, rng=7, accept=model, score=score)
    assert r.feasible and len(pools) == 1 and len(pools[0]) >= 2
    one_by_one = []
    for g in pools[0]:
        test = pull_test(mesh, g, tip_a, tip_b, StabilityParams(), rng=7)
        least = 0.0 if not test.equilibrium else min(test.force[d] for d in DIRECTIONS)
        one_by_one.append(min(least, DYNAMOMETER_LIMIT))
    assert scores[0] == pytest.approx(one_by_one, rel=1e-6, abs=1e-9)
    chosen = by_holding(pools[0], one_by_one)[0]
    assert grasp_key(r.best) == grasp_key(chosen)
    assert r.best.holds == pytest.approx(max(one_by_one), rel=1e-6)
    # the best-fitting executable grasp is recorded beside it (Fig 11 is drawn from it)
    assert r.best_fit is not None and r.best_fit.objective <= r.best.objective + 1e-15


@pytest.mark.slow
def test_on_a_box_tipforge_plan_takes_the_central_grasp_and_it_holds_the_closed_forms():
    """Flat 20 × 30 mm pads on a 50 × 70 × 120 mm box with Baxter's gripper, through the
    public tipforge.plan (the choice by holding): the grasp goes through the centre of mass
    and holds 2 μ F along the face (±X^F, ±Y^F) and 2 F along the closing axis (±Z^F, capped
    at 30 N in the score) within the verdict's tie band; its holding score is the least of the
    six. Seeds 0 and 1 (~40 s)."""
    pad = flat(BOX_TIP)
    box = trimesh.creation.box(extents=[0.05, 0.07, 0.12])
    sp = StabilityParams()
    for seed in (0, 1):
        r = tipforge.plan(box, pad, pad, PlannerParams(), rng=seed)
        assert r.feasible and r.best.collision_free, seed
        assert r.best.com_distance < 0.002, (seed, r.best.com_distance)
        held = pull_test(box, r.best, pad, pad, sp, rng=seed)
        for d in ("+X", "-X", "+Y", "-Y"):
            assert forces_tie(held.force[d], 2 * sp.mu * sp.grip_force), (seed, d, held.force)
        for d in ("+Z", "-Z"):
            assert forces_tie(held.force[d], 2 * sp.grip_force), (seed, d, held.force)
        assert r.best.holds == pytest.approx(min(min(held.force.values()), DYNAMOMETER_LIMIT),
                                             rel=1e-6)


def test_the_papers_mode_returns_eq_12s_best_unasked():
    """PlannerParams.paper through tipforge.plan is Algorithm 2 alone: the same grasp as the
    planner without any scorer or rest test, its holding score unset, best_fit the best."""
    mesh = benchmark_mesh("tri-prism")
    pad = flat(TipShape())
    params = PlannerParams.paper(iterations=8, levels=2)
    r = tipforge.plan(mesh, pad, pad, params, rng=3)
    plain = plan_by_fit(mesh, pad, pad, params, rng=3)
    assert r.feasible and grasp_key(r.best) == grasp_key(plain.best)
    assert r.best.holds is None and r.best_fit is not None
    assert grasp_key(r.best_fit) == grasp_key(r.best)
    assert all(r.best.objective <= g.objective for g in r.top)


def test_where_the_pool_holds_nothing_the_search_goes_on_and_the_note_says_so():
    """A score under which nothing holds: the pool counts as refused, the plan asks the rest
    test beyond it, returns a grasp off the pool's places and says why."""
    box = trimesh.creation.box(extents=[0.04, 0.05, 0.06])
    pad = flat(TipShape())
    pools: list = []

    def nothing_holds(grasps):
        pools.append(list(grasps))
        return [0.0] * len(grasps)

    def refuse_the_pool(grasps):
        keys = {grasp_key(g) for pool in pools for g in pool}
        return [grasp_key(g) not in keys for g in grasps]

    r = plan_by_fit(box, pad, pad, SMALL, rng=0, accept=refuse_the_pool, score=nothing_holds)
    assert pools and r.feasible
    assert grasp_key(r.best) not in {grasp_key(g) for g in pools[0]}
    assert "not held at rest" in r.note
    assert np.isfinite(r.best.objective)
