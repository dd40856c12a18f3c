"""Grasp planning as a user calls it, ``tipforge.plan``: the planner (:mod:`tipforge.planner`)
with the stability model (:mod:`tipforge.stability`) wired in as what it chooses by.

In the realistic mode (the default :class:`~tipforge.planner_params.PlannerParams`) the plan
chooses by holding: of its distinct executable grasps, the one that holds the most (the pull
model's least break force over six directions, capped at the dynamometer's 30 N), the best fit
(eq. 12) among those that tie; a grasp with no rest pose holds 0 N. In the paper's mode
(:meth:`PlannerParams.paper`) it is Algorithm 2 alone: eq. 12's best, not asked whether it
holds. The planning code never imports the stability model; this module joins them
(docs/design.md, "The grasp that holds").
"""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from tipforge.fingertip import Design
from tipforge.grasp import GraspPlan
from tipforge.perception import Observed
from tipforge.planner import plan as plan_by_fit
from tipforge.planner_params import PlannerParams
from tipforge.stability import Holding, StabilityParams

__all__ = ["plan"]


def plan(
    mesh: trimesh.Trimesh,
    tip_a: Design,
    tip_b: Design,
    params: PlannerParams | None = None,
    rng: np.random.Generator | int | None = None,
    *,
    stability: StabilityParams | None = None,
    method: str = "screened",
    centres: ArrayLike | None = None,
    observed: Observed | None = None,
) -> GraspPlan:
    """The grasp a gripper should make on ``mesh`` with fingertips ``tip_a`` and ``tip_b``.

    Parameters
    ----------
    mesh : the object (metres); need not be watertight.
    tip_a, tip_b : fingertip designs with the same pad box.
    params : :class:`PlannerParams` (default: the realistic planner with Baxter's gripper;
        :meth:`PlannerParams.paper` for Algorithm 2 to the letter, chosen by fit alone).
    rng : seed of the object's surface sampling and of the grasp centres; an integer seed
        also seeds the stability model's sampling (a generator: seed 0 there), so a plan is
        reproduced from its seed.
    stability : :class:`StabilityParams` the grasps are scored with (grip force, μ, layer;
        defaults documented there). Realistic mode only.
    method, centres : as :func:`tipforge.planner.plan`.
    observed : what a sensor saw (:mod:`tipforge.perception`): the stability model then
        holds the observed points and the unseen surface's samples about their observed
        centroid (a carved solid's own centre of mass lies in space it may occupy).

    Returns a :class:`GraspPlan`: ``best`` carries its holding score (``Grasp.holds``, N) in
    the realistic mode, and ``best_fit`` the executable grasp of least objective.
    """
    params = params or PlannerParams()
    if params.mode == "paper":
        return plan_by_fit(mesh, tip_a, tip_b, params, rng=rng, method=method,
                           centres=centres, observed=observed)
    seed = int(rng) if isinstance(rng, (int, np.integer)) else 0
    model = holding_model(mesh, tip_a, tip_b, stability, seed, observed)
    return plan_by_fit(mesh, tip_a, tip_b, params, rng=rng, method=method, centres=centres,
                       observed=observed, accept=model, score=model.forces)


def holding_model(mesh: trimesh.Trimesh, tip_a: Design, tip_b: Design,
                  params: StabilityParams | None, seed: int,
                  observed: Observed | None = None) -> Holding:
    """The stability model the realistic plan chooses by: on the object's mesh sampled with
    ``seed`` (the same sampling as :func:`tipforge.stability.pull_test` with that seed), or
    on a perceived object's points about their observed centroid."""
    if observed is None:
        return Holding(mesh, tip_a, tip_b, params, seed)
    return Holding.of_cloud(observed.area_cloud, observed.cloud.points.mean(axis=0),
                            tip_a, tip_b, params)
