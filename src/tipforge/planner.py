"""Hierarchical grasp planning for parallel grippers (Section V, eq. 11-12, Algorithm 2).

Algorithm 2: a grasp centre ``g_c``; lines through it along ``d(α, β)`` over an α × β grid; on
each line a contact pair ``c1`` (along ``+d``), ``c2`` (along ``-d``) with normals ``n1, n2``;
pairs that pass the feasibility tests are swept over the shared pointing direction ``t`` about the
grasp axis; both contact areas are extracted (eq. 1-2) and scored against the two fingertips
(eq. 12 with the finger swap, :mod:`tipforge.matching`). Levels 1..L shrink the ranges by κ
around the best so far.

Two modes share that search (:class:`PlannerParams`):

- **the paper's** (:meth:`PlannerParams.paper`), Algorithm 2 to the letter: one centre sampled
  within 5 mm of the point cloud's centroid, the two outermost intersections of each line,
  eq. 11 (``Ω1 ≤ |c1 - c2| ≤ Ω2``, ``|n1 + n2| ≤ ε``) and no gripper body; it reproduces
  Fig 10/11;
- **the realistic default**, for a gripper that is a body: grasp centres spread through the
  object (its centre of mass and points on its medial structure, ranked by a coarse first level
  before the full search), every pair of crossings of a line that bounds solid material
  (a bowl's wall, a ring's tube), antipodality by the friction cone of μ, the fingers' opening
  inside the gripper's limits with a margin, the fingers and palm checked against the object at
  the grasp and on the approach (:mod:`tipforge.gripper`), and a preference for grasp axes near
  the centre of mass (``com_weight``).

Decisions where the paper is silent:

- ``d(α, β) = (cos β cos α, cos β sin α, sin β)`` in the search frame (default: world axes);
  ``t = 0`` is ``∂d/∂β``, positive ``t`` turns it towards ``d × ∂d/∂β``.
- The grid: α and β are Algorithm 2's closed ``linspace``; a row of β at the pole (``cos β =
  0``), where every α is the same line, is cast once; ``t`` over a whole turn (level 1) is a
  half-open grid centred on ``t*``, so no pointing is sampled twice.
- The contact normal is the mean of the sampled normals within ``normal_radius`` of the hit
  (:func:`tipforge.candidates.contact_normals`): the pad sees the surface around the contact.
- Levels after the first keep the previous best when they find nothing better; a plan with no
  feasible candidate anywhere is ``feasible=False`` with the counts, not an exception.
- The objective the search minimises is eq. 12's cost plus ``com_weight`` times the squared
  distance from the centre of mass to the grasp axis; a plan reports both, and the cost stays
  eq. 12's γ.

Methods (:mod:`tipforge.matching`): ``"screened"`` (default), ``"exact"`` (equal to
``"reference"``, Algorithm 2 written out with per-candidate ``extract_area`` and
``difference``), in either mode.

This module is the search (levels, centres, widening, the plan); its pieces live beside it:
:mod:`tipforge.planner_params` (the parameters), :mod:`tipforge.grasp` (what a plan answers),
:mod:`tipforge.plan_scene` (an object prepared for planning and one level cast on it),
:mod:`tipforge.grasp_centres` and :mod:`tipforge.top_grasps` (the grasps a plan returns).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from tipforge.candidates import axis_distance
from tipforge.checks import FloatArray, check_points
from tipforge.fingertip import Design
from tipforge.grasp import Centre, Grasp, GraspPlan
from tipforge.grasp_centres import centroid_centres, medial_centres, ranked_centres
from tipforge.matching import METHODS, Scores
from tipforge.perception import Observed
from tipforge.plan_scene import (
    Accept,
    Collisions,
    HoldScore,
    Scene,
    candidate_grasp,
    cast_level,
    level_grid,
    new_counts,
    prepare,
)
from tipforge.planner_params import (
    ANTIPODAL,
    CENTRE_MODES,
    CROSSINGS,
    MAX_WIDEN,
    PlannerError,
    PlannerParams,
)
from tipforge.top_grasps import (
    by_holding,
    distinct_grasps,
    final_best,
    first_held,
    grasp_key,
    holding_pool,
    with_clearance,
)

# the planner's public vocabulary, used as ``tipforge.planner.X``
__all__ = ["ANTIPODAL", "CENTRE_MODES", "CROSSINGS", "MAX_WIDEN", "Accept", "Centre", "Grasp",
           "GraspPlan", "PlannerError", "PlannerParams", "plan", "search_note", "widened_grid"]


@dataclass(frozen=True)
class _LevelResult:
    """One level's exactly scored candidates as Grasps (index order), its best, and the
    contacts of its feasible pairs."""

    grasps: tuple[Grasp, ...]
    best: Grasp | None
    searched: FloatArray


def _run_level(scene: Scene, method: str, centre: Centre, grid: tuple[FloatArray, ...],
               bound: float, counts: dict[str, int]) -> _LevelResult:
    level, n_lines = cast_level(scene, centre, grid[0], grid[1], grid[2], counts)
    counts["lines"] += n_lines
    counts["feasible_lines"] += len(level.pairs)
    penalty = scene.params.com_weight * axis_distance(level.pairs, scene.com) ** 2
    checker = Collisions(scene, level) if scene.params.gripper is not None else None
    scores: Scores = METHODS[method](scene.matching, level, penalty,
                                     None if checker is None else checker.free, bound, counts)
    grasps = tuple(candidate_grasp(scene, level, int(k), scores.parts[i],
                                   float(scores.objective[i]), checker)
                   for i, k in enumerate(scores.index))
    best = None if scores.best is None else grasps[scores.best]
    searched = np.concatenate([level.pairs.c1, level.pairs.c2])
    return _LevelResult(grasps=grasps, best=best, searched=searched)



@dataclass(frozen=True)
class _Search:
    """The hierarchy from one centre: every exactly scored candidate and the best."""

    best: Grasp | None
    grasps: list[Grasp]
    searched: list[FloatArray]
    centres: list[Centre]


def _search(scene: Scene, method: str, centres: list[Centre], counts: list[dict[str, int]],
            found: tuple[Grasp | None, ...] = (),
            first: tuple[int, int] | None = None) -> _Search:
    """Algorithm 2's levels from the given centres: level 1 from each, the later levels from
    the centre whose level 1 found the best objective (with one centre, Algorithm 2 itself).
    With ``found`` (the coarse ranking's grasp from each centre, the centres in rank order),
    level 1 runs from the ``refine_centres`` first centres, and from further ones in rank order
    while no grasp has been found; a centre's level 1 must beat its coarse grasp to replace
    it. ``first``: level 1's samples per α and β range and of t (default ``iterations``
    each; widening refines them)."""
    p = scene.params
    first = (int(p.iterations), int(p.iterations)) if first is None else first
    grasps: list[Grasp] = [g for g in found if g is not None]
    searched: list[FloatArray] = []
    best: Grasp | None = None
    best_centre = centres[0]
    used: list[Centre] = []
    for i, centre in enumerate(centres):
        if i >= (p.refine_centres if found else len(centres)) and best is not None:
            break  # enough centres searched in full, and a grasp found
        incumbent = found[i] if i < len(found) else None
        result = _run_level(scene, method, centre, level_grid(p, (0.0, 0.0, 0.0), 0, *first),
                            np.inf if incumbent is None else incumbent.objective, counts[0])
        grasps.extend(result.grasps)
        searched.append(result.searched)
        used.append(centre)
        for g in (incumbent, result.best):
            if g is not None and (best is None or g.objective < best.objective):
                best, best_centre = g, centre
    level_pts = [np.concatenate(searched) if searched else np.zeros((0, 3))]
    if best is None:
        return _Search(best=None, grasps=grasps, searched=level_pts, centres=used)
    for level in range(1, p.levels):
        result = _run_level(scene, method, best_centre,
                            level_grid(p, (best.alpha, best.beta, best.t), level,
                                       int(p.iterations)),
                            best.objective, counts[level])
        grasps.extend(result.grasps)
        level_pts.append(result.searched)
        # strict improvement, in (α, β, t) order: Algorithm 2 line 18
        if result.best is not None and result.best.objective < best.objective:
            best = result.best
    return _Search(best=best, grasps=grasps, searched=level_pts, centres=used)



def _centres_searched(scene: Scene, method: str, centres: ArrayLike | None,
                      gen: np.random.Generator, counts: list[dict[str, int]]
                      ) -> tuple[list[Centre], list[_Search]]:
    """The candidate grasp centres and the searches from them: given or sampled centres each
    get the whole search (Algorithm 2 per centre); medial centres are ranked by a coarse
    search and searched together."""
    params = scene.params
    if centres is not None or params.centre_mode == "centroid":
        points = (check_points(centres, "grasp centres", allow_empty=False)
                  if centres is not None else centroid_centres(scene.cloud, params,
                                                                scene.frame, gen))
        candidates = [Centre(point=c, frame=scene.frame) for c in points]
        return candidates, [_search(scene, method, [c], counts) for c in candidates]
    candidates = medial_centres(scene, int(params.centres), gen)
    ranked = ranked_centres(scene, candidates)
    found = [_search(scene, method, ranked, counts, (None,) * len(ranked))]
    for round_ in range(1, int(params.widen) + 1):
        if found[-1].best is not None:
            break
        if round_ >= 2:  # further centres, farthest from those searched, after the ranked ones
            more = medial_centres(scene, int(params.centres), gen, candidates)
            candidates, ranked = candidates + more, ranked + more
        # in rank order, stopping as level 1 does once a grasp is found
        found.append(_search(scene, method, ranked, counts, (None,) * len(ranked),
                             first=widened_grid(int(params.iterations), round_)))
    return candidates, found


@dataclass(frozen=True)
class _Returned:
    """What a plan returns: its grasp, its top list, the best-fitting executable grasp, every
    search made, and the rounds searched past refused places."""

    best: Grasp | None
    top: tuple[Grasp, ...]
    best_fit: Grasp | None
    found: list[_Search]
    held_rounds: int


def _returned(scene: Scene, method: str, centres: ArrayLike | None, gen: np.random.Generator,
              counts: list[dict[str, int]], found: list[_Search]) -> _Returned:
    """The grasp a plan returns and the rest of :class:`_Returned`: with a holding score, the
    pool's grasp that holds the most (:func:`_chosen_by_holding`); else the best by objective
    the ``accept`` test holds, searching past refused places (:func:`_held_elsewhere`) only
    where every grasp found was refused."""
    p = scene.params
    best, everything, _ = _merged(found, p.levels)
    if scene.score is not None:
        chosen = _chosen_by_holding(scene, everything, found)
        if chosen is not None:
            return chosen if chosen.best is not None else _held_search(
                scene, method, centres, gen, counts, found, everything, chosen.best_fit)
    top = distinct_grasps(scene, everything, p.top_k, p.distinct_distance)
    best = final_best(scene, best, top)
    if best is not None and scene.score is not None:  # a plan that chooses by holding says it
        best = by_holding([best], list(scene.score([best])))[0]
    if best is not None or not scene.unheld or p.gripper is None:
        return _Returned(best=best, top=top, best_fit=best if scene.accept is None else None,
                         found=found, held_rounds=0)
    # the held rounds' work is not the plan's level counts (those count the gripper's
    # rejections, and the rounds reject refused places too): the note tells of them
    best, again, rounds = _held_elsewhere(scene, method, centres, gen,
                                          [new_counts() for _ in counts])
    return _Returned(best=best, top=() if best is None else (best,), best_fit=None,
                     found=found + again, held_rounds=rounds)


def _chosen_by_holding(scene: Scene, everything: list[Grasp], found: list[_Search]
                       ) -> _Returned | None:
    """The choice by holding (docs/design.md): the pool of distinct executable grasps
    (:func:`tipforge.top_grasps.holding_pool`) scored in one batch, returned in the order of
    :func:`tipforge.top_grasps.by_holding`; None without an executable grasp, a result with no
    ``best`` where none of the pool holds anything (its grasps then count as refused)."""
    p = scene.params
    pool = holding_pool(scene, everything, int(p.top_k), float(p.distinct_distance))
    if not pool or scene.score is None:
        return None
    ordered = by_holding(pool, list(scene.score(pool)))
    held = [g for g in ordered if g.holds]
    fit = grasp_key(min(pool, key=lambda g: g.objective))
    best_fit = next(g for g in ordered if grasp_key(g) == fit)
    if not held:
        scene.unheld.extend(pool)
        return _Returned(best=None, top=(), best_fit=best_fit, found=found, held_rounds=0)
    return _Returned(best=held[0], top=tuple(held[:int(p.top_k)]), best_fit=best_fit,
                     found=found, held_rounds=0)


def _held_search(scene: Scene, method: str, centres: ArrayLike | None,
                 gen: np.random.Generator, counts: list[dict[str, int]], found: list[_Search],
                 everything: list[Grasp], best_fit: Grasp | None) -> _Returned:
    """Where no grasp of the pool holds anything: the best grasp by objective beyond the
    pool's places that the ``accept`` test holds at rest, then the searches past refused
    places; the grasp found is scored."""
    p = scene.params
    ranked = sorted(everything, key=lambda g: g.objective)
    held = first_held(scene, ranked, p.distinct_distance)
    rounds, again = 0, list[_Search]()
    if held is not None:
        held = with_clearance(scene, [held])[0]
    elif p.gripper is not None:
        held, again, rounds = _held_elsewhere(scene, method, centres, gen,
                                              [new_counts() for _ in counts])
    if held is not None and scene.score is not None:
        held = by_holding([held], list(scene.score([held])))[0]
    return _Returned(best=held, top=() if held is None else (held,), best_fit=best_fit,
                     found=found + again, held_rounds=rounds)


#: Searches for a held grasp once the ``accept`` test refused every grasp the gripper
#: executes among those found: each searches again (widening as the first search does), the
#: neighbourhoods of all refused grasps treated as taken, and asks the best grasps it finds.
#: A finer grid's candidates are near copies of fewer places, so without these it lost
#: grasps (docs/benchmarks.md, the planner grid); the rounds cost only a plan that had none.
HELD_ROUNDS = 2


def _every_centre(candidates: list[Centre], drawn: list[Centre]) -> list[Centre]:
    """The candidate centres (every centre the first search used is one), then those the held
    rounds drew (searched or not) beside them."""
    seen = {c.point.tobytes() for c in candidates}
    out = list(candidates)
    for c in drawn:
        if c.point.tobytes() not in seen:
            seen.add(c.point.tobytes())
            out.append(c)
    return out


def _held_elsewhere(scene: Scene, method: str, centres: ArrayLike | None,
                    gen: np.random.Generator, counts: list[dict[str, int]]
                    ) -> tuple[Grasp | None, list[_Search], int]:
    """The best held grasp away from every refused one, the searches made for it, and the
    rounds used (``HELD_ROUNDS`` when none was found)."""
    made: list[_Search] = []
    try:
        for round_ in range(1, HELD_ROUNDS + 1):
            scene.excluded[:] = scene.unheld
            drawn, found = _centres_searched(scene, method, centres, gen, counts)
            made.extend(found)
            scene.drawn.extend(drawn)
            ranked = sorted(_merged(found, scene.params.levels)[1], key=lambda g: g.objective)
            held = first_held(scene, ranked, scene.params.distinct_distance)
            if held is not None:
                return with_clearance(scene, [held])[0], made, round_
        return None, made, HELD_ROUNDS
    finally:
        scene.excluded.clear()


def widened_grid(iterations: int, round_: int) -> tuple[int, int]:
    """Level 1's samples per α, β range and of t in widening round ``round_``
    (``PlannerParams.widen``): round 1 twice the pointings (the approach directions, where a
    narrow window of a rim or a wall lies), round 2 also every line and one between each two."""
    lines = iterations if round_ < 2 else 2 * (iterations - 1) + 1
    return lines, 2 * iterations


def search_note(params: PlannerParams, best: Grasp | None, rounds: int,
                counts: list[dict[str, int]], centres: int, unheld: int = 0,
                rule: str = "", held_rounds: int = 0) -> str:
    """How the search ended, when that is news (:attr:`GraspPlan.note`): ``rounds`` of
    widening were needed to find ``best``, grasps the ``accept`` test refused (``unheld``),
    ``held_rounds`` searches past the refused grasps' places, or why none was found; then
    ``rule``, how a perceived object's unseen side was treated."""
    told = _search_outcome(params, best, rounds, counts, centres, unheld)
    if held_rounds:
        told += (f" (found by searching past the refused grasps' places, {held_rounds} of "
                 f"{HELD_ROUNDS} rounds)" if best is not None else
                 f" (none either in {HELD_ROUNDS} searches past their places)")
    return f"{told}; {rule}".strip("; ") if rule else told


def _search_outcome(params: PlannerParams, best: Grasp | None, rounds: int,
                    counts: list[dict[str, int]], centres: int, unheld: int) -> str:
    some = "1 better grasp the gripper executes is" if unheld == 1 else (
        f"{unheld} better grasps the gripper executes are")
    refused = (f"; {some} not held at rest by the pads (the stability model)" if unheld
               else "")
    if best is not None:
        found = "" if rounds == 0 else (f"found after widening the search ({rounds} of "
                                        f"{params.widen} rounds)")
        return (found + refused).lstrip("; ")
    if unheld:
        which = ("the one grasp asked that the gripper executes is" if unheld == 1 else
                 f"each of the {unheld} grasps asked that the gripper executes is")
        return (f"no grasp the pads hold at rest: {which} squeezed out under no load (the "
                f"stability model)")
    lines, pairs = counts[0]["lines"], counts[0]["feasible_lines"]
    unobserved = sum(c.get("unobserved", 0) for c in counts)
    if pairs == 0 and unobserved:
        return (f"no grasp with both contacts on observed surface: {unobserved} contact pairs "
                f"on {lines} lines from {centres} centres had a contact where no point was "
                f"seen, and no other pair passed the feasibility tests")
    if pairs == 0:
        return (f"no contact pair passed the feasibility tests (opening, antipodality) on "
                f"any of {lines} lines from {centres} centres")
    if params.gripper is None:
        return f"no candidate with enough points among {counts[0]['evaluated']}"
    spent = f"after {rounds} widening rounds" if rounds else "with no widening (widen = 0)"
    return (f"no grasp the gripper can execute: {counts[0]['rejected']} candidates from "
            f"{centres} centres collide with it ({spent})")


def _merged(found: list[_Search], levels: int
            ) -> tuple[Grasp | None, list[Grasp], list[list[FloatArray]]]:
    """The searches' best grasp, all their scored grasps, and their searched contacts per
    level."""
    searched: list[list[FloatArray]] = [[] for _ in range(levels)]
    best: Grasp | None = None
    everything: list[Grasp] = []
    for f in found:
        everything.extend(f.grasps)
        for level, pts in enumerate(f.searched):
            searched[level].append(pts)
        if f.best is not None and (best is None or f.best.objective < best.objective):
            best = f.best
    return best, everything, searched


def _checked(params: PlannerParams | None, method: str) -> PlannerParams:
    """The plan's parameters (default :class:`PlannerParams`), and its method checked."""
    params = params or PlannerParams()
    if not isinstance(params, PlannerParams):
        raise PlannerError(f"Expected params to be PlannerParams, got {type(params).__name__}")
    if method not in METHODS:
        raise PlannerError(f"Expected method in {', '.join(map(repr, METHODS))}, got {method!r}")
    return params


def plan(
    mesh: trimesh.Trimesh,
    tip_a: Design,
    tip_b: Design,
    params: PlannerParams | None = None,
    rng: np.random.Generator | int | None = None,
    method: str = "screened",
    centres: ArrayLike | None = None,
    search_frame: ArrayLike | None = None,
    accept: Accept | None = None,
    observed: Observed | None = None,
    score: HoldScore | None = None,
) -> GraspPlan:
    """Plan the grasp whose contact areas best match the two fingertips (Algorithm 2, in the
    mode of ``params``).

    Parameters
    ----------
    mesh : the object (metres); need not be watertight.
    tip_a, tip_b : fingertip designs with the same pad box.
    params : :class:`PlannerParams` (defaults documented there; :meth:`PlannerParams.paper`
        for Algorithm 2 to the letter).
    rng : seed of the object's surface sampling and of the grasp centres.
    method : ``"screened"`` (default), ``"exact"`` or ``"reference"`` (:mod:`tipforge.matching`).
    centres : (k, 3) float grasp centres to use instead of sampling them (all get the full
        search).
    search_frame : (3, 3) rotation whose axes the spherical angles refer to (default: world).
    accept : a test of the grasps about to be returned; a refused best gives way to the next
        accepted grasp (e.g. the stability model's rest pose).
    observed : what a sensor saw (:mod:`tipforge.perception`): ``mesh`` is then the space that
        may be occupied, and a contact counts only on the observed points.
    score : how much each grasp holds (N): the plan then chooses by holding among its distinct
        executable grasps (:func:`tipforge.top_grasps.by_holding`), asking ``accept`` only
        where none holds anything. :func:`tipforge.plan` wires the stability model in.

    Returns a :class:`GraspPlan`.
    """
    t0 = time.perf_counter()
    params = _checked(params, method)
    gen = np.random.default_rng(rng)
    scene = prepare(mesh, tip_a, tip_b, params, gen, search_frame, accept, observed, score)
    counts = [new_counts() for _ in range(params.levels)]
    candidates, found = _centres_searched(scene, method, centres, gen, counts)
    widened = len(found) - 1 if centres is None and params.centre_mode == "spread" else 0
    out = _returned(scene, method, centres, gen, counts, found)
    best, top, found, held_rounds = out.best, out.top, out.found, out.held_rounds
    searched = _merged(found, params.levels)[2]
    note = search_note(params, best, widened, counts, len(candidates), len(scene.unheld),
                       "" if observed is None else observed.rule, held_rounds)
    return GraspPlan(feasible=best is not None, best=best, top=top, levels=tuple(counts),
                     searched=tuple(np.concatenate(s) if s else np.zeros((0, 3))
                                    for s in searched),
                     centres=np.array([c.point for c in _every_centre(candidates, scene.drawn)]),
                     com=scene.com, searched_centres=np.array(
                         [c.point for f in found for c in f.centres]).reshape(-1, 3),
                     seconds=time.perf_counter() - t0, method=method, mode=params.mode,
                     gripper=None if params.gripper is None else params.gripper.name,
                     widened=widened, note=note, best_fit=out.best_fit)
