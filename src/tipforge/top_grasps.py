"""The grasps a plan returns: the distinct best grasps beside the best (the top-k list), each
accepted by the gripper's check and the plan's ``accept`` test, with its clearance resolved."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from tipforge.grasp import Grasp
from tipforge.gripper import collision_free
from tipforge.plan_scene import Scene

#: Candidates the top-k list tests for the gripper at most, beyond what the search tested:
#: the list is a convenience beside the best grasp, not worth an unbounded search.
TOP_CHECKS = 64


def grasp_key(g: Grasp) -> tuple[float, ...]:
    return (*g.c1, *g.c2, *g.pointing)


#: Candidates, by objective, among which the top-k list is chosen.
TOP_POOL = 256


def distinct_grasps(scene: Scene, grasps: list[Grasp], k: int, distance: float
                    ) -> tuple[Grasp, ...]:
    """The ``k`` best grasps by objective whose contacts differ by ``distance``, each accepted
    by the gripper's check (tested now, in batches, where the search did not): among the
    ``TOP_POOL`` best candidates, testing at most ``TOP_CHECKS`` of them."""
    pool = sorted(grasps, key=lambda g: g.objective)[:TOP_POOL]
    if not pool:
        return ()
    c1 = np.array([g.c1 for g in pool])
    c2 = np.array([g.c2 for g in pool])
    same = np.maximum(np.linalg.norm(c1[:, None] - c1[None], axis=2),
                      np.linalg.norm(c2[:, None] - c2[None], axis=2))
    flipped = np.maximum(np.linalg.norm(c1[:, None] - c2[None], axis=2),
                         np.linalg.norm(c2[:, None] - c1[None], axis=2))
    near = np.minimum(same, flipped) < distance           # (n, n)
    alive = np.ones(len(pool), dtype=bool)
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
            if ok and not (chosen and near[j, chosen].any()):
                chosen.append(j)
                alive &= ~near[j]
                if len(chosen) == k:
                    break
    # the search certified the verdicts; the returned grasps get their clearance resolved (the
    # same verdict by construction: tipforge.collision, "One verdict")
    return tuple(sorted(with_clearance(scene, [pool[i] for i in chosen]),
                        key=lambda g: g.objective))


def returnable(scene: Scene, grasps: list[Grasp]) -> list[bool]:
    """Which grasps the planner may return: the gripper's check accepts them and, with an
    ``accept`` test (the stability model's rest pose, passed in by the evaluate stage), so does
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
    if not returnable(scene, [best])[0]:
        return top[0] if top else None
    return with_clearance(scene, [best])[0]

