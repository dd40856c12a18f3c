"""The grasps a plan returns: the distinct best grasps beside the best (the top-k list), each
accepted by the gripper's check and the plan's ``accept`` test, with its clearance resolved."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from tipforge.defaults import DYNAMOMETER_LIMIT, TIE_FORCE_ABS, TIE_FORCE_REL
from tipforge.grasp import Grasp
from tipforge.gripper import collision_free
from tipforge.plan_scene import Scene, near_grasps, pair_distances

#: Candidates the top-k list tests for the gripper at most, beyond what the search tested:
#: the list is a convenience beside the best grasp, not worth an unbounded search.
TOP_CHECKS = 64


def grasp_key(g: Grasp) -> tuple[float, ...]:
    return (*g.c1, *g.c2, *g.pointing)


#: Candidates, by objective, among which the top-k list is chosen.
TOP_POOL = 256

#: When the ``accept`` test refuses every grasp of the pool the gripper executes, the search
#: for a held grasp goes on down the whole ranked list, asking only grasps farther than
#: ``distinct_distance`` from every refused one (a refused grasp's near copies sit on the
#: same pads' footing), at most this many more asks and gripper checks. Without it a finer
#: grid lost grasps: its pool is near copies of fewer places (docs/benchmarks.md, the planner
#: grid: 68 of 70 shipped plans at iter 9, 60 at 12, 64 at 13). Each ask is one settle of the
#: stability model (about 850 poses).
HELD_SEARCH_ASKS = 48
HELD_SEARCH_CHECKS = 256
#: Grasps asked together (one batched settle, one batched gripper check).
HELD_SEARCH_BATCH = 8


def distinct_grasps(scene: Scene, grasps: list[Grasp], k: int, distance: float,
                    key: Callable[[Grasp], float] | None = None) -> tuple[Grasp, ...]:
    """The ``k`` best grasps by objective (or by ``key``) whose contacts differ by
    ``distance``, each accepted by the gripper's check (tested now, in batches, where the
    search did not): among the ``TOP_POOL`` best candidates, testing at most ``TOP_CHECKS`` of
    them."""
    ordered = sorted(grasps, key=key or (lambda g: g.objective))
    pool = ordered[:TOP_POOL]
    if not pool:
        return ()
    c1 = np.array([g.c1 for g in pool])
    c2 = np.array([g.c2 for g in pool])
    near = pair_distances(c1, c2, c1, c2) < distance      # (n, n)
    alive = np.ones(len(pool), dtype=bool)
    copies: dict[tuple[float, ...], list[int]] = {}  # one candidate reached twice is asked once
    for n, g in enumerate(pool):
        copies.setdefault(grasp_key(g), []).append(n)
    chosen: list[int] = []
    tested = 0
    while alive.any() and len(chosen) < k:
        batch: list[int] = []
        for i in np.flatnonzero(alive):
            if len(batch) >= 2 * (k - len(chosen)):
                break
            if batch and near[i, batch].any():
                continue
            if pool[i].collision_free is None and scene.params.gripper is not None:
                if tested >= TOP_CHECKS:
                    alive[i] = False
                    continue
                tested += 1
            batch.append(int(i))
        if not batch:
            break
        alive[batch] = False
        checked = checked_all(scene, [pool[i] for i in batch])
        held = returnable(scene, checked)
        for j, g, ok in zip(batch, checked, held, strict=True):
            pool[j] = g
            alive[copies[grasp_key(g)]] = False
            if ok and not (chosen and near[j, chosen].any()):
                chosen.append(j)
                alive &= ~near[j]
                if len(chosen) == k:
                    break
    chosen_grasps: list[Grasp] = [pool[i] for i in chosen]
    if not chosen and scene.unheld:
        further = first_held(scene, pool + ordered[TOP_POOL:], distance)
        chosen_grasps = [] if further is None else [further]
    # the search certified the verdicts; the returned grasps get their clearance resolved (the
    # same verdict by construction: tipforge.collision, "One verdict")
    return tuple(sorted(with_clearance(scene, chosen_grasps),
                        key=key or (lambda g: g.objective)))


def first_held(scene: Scene, ordered: list[Grasp], distance: float) -> Grasp | None:
    """The best grasp of ``ordered`` (by objective) that the gripper executes and the
    ``accept`` test holds, asking only grasps farther than ``distance`` from every grasp it
    refused so far (``scene.unheld``, which gains those refused before the one held), in
    batches, within ``HELD_SEARCH_ASKS`` asks and ``HELD_SEARCH_CHECKS`` gripper checks; None
    when none is found within them."""
    if scene.accept is None:
        return None
    asks = checks = 0
    rest = list(ordered)
    while rest and asks < HELD_SEARCH_ASKS and checks < HELD_SEARCH_CHECKS:
        batch: list[Grasp] = []
        later: list[Grasp] = []  # near a batch-mate: asked in a later batch if still apart
        unchecked = 0
        refused = {grasp_key(g) for g in scene.unheld}
        by_refused = (near_grasps(scene.unheld, np.array([g.c1 for g in rest]),
                                  np.array([g.c2 for g in rest]), distance)  # once per batch
                      if scene.unheld else np.zeros(len(rest), dtype=bool))
        for g, near_refused in zip(rest, by_refused, strict=True):
            if (len(batch) >= min(HELD_SEARCH_BATCH, HELD_SEARCH_ASKS - asks)
                    or unchecked >= HELD_SEARCH_CHECKS - checks):
                later.append(g)
            elif g.collision_free is False or grasp_key(g) in refused or near_refused:
                continue
            elif near_any(g, batch, distance):
                later.append(g)
            else:
                batch.append(g)
                unchecked += g.collision_free is None
        rest = later
        checks += unchecked
        free = [g for g in checked_all(scene, batch) if g.collision_free is not False]
        asks += len(free)
        for g, ok in zip(free, scene.accept(free) if free else [], strict=True):
            if ok:
                return g  # those after it in the batch are worse: not counted as refused
            scene.unheld.append(g)
    return None


def near_any(g: Grasp, others: list[Grasp], distance: float) -> bool:
    """Whether ``g``'s contacts lie within ``distance`` of some grasp of ``others``'."""
    return bool(others) and bool(near_grasps(others, np.array([g.c1]), np.array([g.c2]),
                                             distance)[0])


def returnable(scene: Scene, grasps: list[Grasp]) -> list[bool]:
    """Which grasps the planner may return: the gripper's check accepts them and, with an
    ``accept`` test (the stability model's rest pose, passed in by :func:`tipforge.plan`), so does
    it; the test is asked only of the few grasps about to be returned, and counted."""
    ok = [g.collision_free is not False for g in grasps]
    if scene.accept is None or not any(ok):
        return ok
    asked = [g for g, o in zip(grasps, ok, strict=True) if o]
    verdict = iter(scene.accept(asked))
    out = [bool(next(verdict)) if o else False for o in ok]
    scene.unheld.extend(g for g, o, h in zip(grasps, ok, out, strict=True) if o and not h)
    return out


def with_clearance(scene: Scene, grasps: list[Grasp]) -> list[Grasp]:
    """Accepted grasps with their clearance resolved (the search's check certifies the verdict
    only, to save time on the many candidates it tests)."""
    spec, dist = scene.params.gripper, scene.distance
    if spec is None or dist is None or not grasps:
        return grasps
    out = collision_free(spec, dist, np.array([g.c1 for g in grasps]),
                         np.array([g.c2 for g in grasps]), np.array([g.pointing for g in grasps]),
                         np.array([g.standoff1 for g in grasps]),
                         np.array([g.standoff2 for g in grasps]), grasps[0].tip)
    return [replace(g, collision_free=bool(ok), clearance=float(c))
            for g, ok, c in zip(grasps, out.free, out.clearance, strict=True)]


def checked_all(scene: Scene, grasps: list[Grasp]) -> list[Grasp]:
    """``grasps`` with the gripper's verdict and clearance, tested in one batch where missing."""
    spec, dist = scene.params.gripper, scene.distance
    todo = [i for i, g in enumerate(grasps) if g.collision_free is None]
    if spec is None or dist is None or not todo:
        return list(grasps)
    sel = [grasps[i] for i in todo]
    out = collision_free(spec, dist, np.array([g.c1 for g in sel]),
                         np.array([g.c2 for g in sel]), np.array([g.pointing for g in sel]),
                         np.array([g.standoff1 for g in sel]),
                         np.array([g.standoff2 for g in sel]), sel[0].tip, clearance_of=False)
    result = list(grasps)
    for j, i in enumerate(todo):
        result[i] = replace(grasps[i], collision_free=bool(out.free[j]),
                            clearance=float(out.clearance[j]))
    return result


def final_best(scene: Scene, best: Grasp | None, top: tuple[Grasp, ...]) -> Grasp | None:
    """The best grasp as returned: the top list's copy of it (its clearance resolved), or it
    with its clearance resolved now; one the ``accept`` test refuses gives way to the best of
    the top list (which holds only grasps it accepts)."""
    if best is None:
        return None
    same = [g for g in top if grasp_key(g) == grasp_key(best)]
    if same:
        return same[0]
    refused = any(grasp_key(g) == grasp_key(best) for g in scene.unheld)  # asked once
    if refused or not returnable(scene, [best])[0]:
        return top[0] if top else None
    return with_clearance(scene, [best])[0]



# --- the choice by holding --------------------------------------------------------------------

#: The pool the realistic planner chooses from by holding: the ``top_k`` distinct executable
#: grasps by its objective (eq. 12 and the weak centre-of-mass term), and the ``top_k`` by eq.
#: 12 with a strong one, ``POOL_COM_WEIGHT`` (ten times ``PlannerParams.com_weight``: re-planned
#: with it on the shipped benchmark, the designed pairs' median least break force rose from
#: 1.6-4.8 N to 7.5-9.8 N while flat pads kept theirs; issue 38's measurement at e5e4d0c). A
#: pull through the centre of mass turns an object in pads that grip it far from there.
POOL_COM_WEIGHT = 1.6e-2
#: Holding scores are compared capped at the paper's dynamometer limit: past it a grasp holds
#: what the paper's test can tell, and more does not outrank a better fit.
HOLD_CAP = DYNAMOMETER_LIMIT


def holding_pool(scene: Scene, grasps: list[Grasp], k: int, distance: float
                 ) -> list[Grasp]:
    """The grasps the choice by holding compares (``POOL_COM_WEIGHT``): distinct executable
    grasps, the best by objective first, then the best by eq. 12 with a strong pull towards
    the centre of mass, copies dropped; no ``accept`` test is asked (holding is the test)."""
    free = replace(scene, accept=None)
    by_fit = distinct_grasps(free, grasps, k, distance)
    by_com = distinct_grasps(free, grasps, k, distance,
                             key=lambda g: g.cost + POOL_COM_WEIGHT * g.com_distance ** 2)
    seen: set[tuple[float, ...]] = set()
    out = []
    for g in (*by_fit, *by_com):
        if grasp_key(g) not in seen:
            seen.add(grasp_key(g))
            out.append(g)
    return out


def by_holding(grasps: list[Grasp], forces: list[float]) -> list[Grasp]:
    """``grasps`` in the order the realistic planner returns them, each with its holding score
    (``Grasp.holds``, capped at ``HOLD_CAP``): repeatedly, of the grasps left whose score ties
    the greatest left (within max(1 N, 10 %): ``defaults.forces_tie``), the one of least
    objective (eq. 12 and the weak centre-of-mass term: the order the plan ranks by fit, so a
    pool that ties throughout returns the best fit). A grasp that holds nothing (no rest
    pose: 0 N) never comes before one that holds."""
    left = [(g, min(float(f), HOLD_CAP)) for g, f in zip(grasps, forces, strict=True)]
    out: list[Grasp] = []
    while left:
        top = max(f for _, f in left)
        band = max(TIE_FORCE_ABS, TIE_FORCE_REL * top)
        near = [i for i, (_, f) in enumerate(left) if f >= top - band and (f > 0 or top == 0)]
        pick = min(near, key=lambda i: left[i][0].objective)
        g, f = left.pop(pick)
        out.append(replace(g, holds=f))
    return out
