"""An object prepared for planning with two fingertips (:class:`Scene`: its point cloud, rays,
the fingertips' screening tables, the gripper's standoffs and distance field), and what a level
of Algorithm 2 does on it: cast the lines, find the contact pairs, keep those that pass the
feasibility tests (eq. 11, or the gripper's opening and the friction cone), check candidates
against the gripper and turn a scored candidate into a :class:`tipforge.grasp.Grasp`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from tipforge import bezier
from tipforge.candidates import (
    ContactPairs,
    Level,
    axis_distance,
    eq11,
    friction_cone,
    level_candidates,
    level_lines,
    outermost_pairs,
    pointing_grid,
    solid_pairs,
)
from tipforge.checks import FloatArray
from tipforge.collision import CELL_MIN, ObjectDistance
from tipforge.contact import SCREEN_VOXEL, DifferenceTarget, HeightTable
from tipforge.fingertip import Design
from tipforge.grasp import Centre, Grasp
from tipforge.gripper import collision_free
from tipforge.matching import Fingertip, Matching
from tipforge.perception import Observed, observed_contacts
from tipforge.planner_params import PlannerError, PlannerParams
from tipforge.rays import RayScene
from tipforge.sampling import PointCloud, centre_of_mass, check_mesh, sample_surface


@dataclass(frozen=True)
class Scene:
    """An object prepared for planning with two fingertips."""

    mesh: trimesh.Trimesh
    cloud: PointCloud
    tree: cKDTree
    rays: RayScene
    matching: Matching
    params: PlannerParams
    frame: FloatArray
    com: FloatArray
    standoffs: tuple[float, float]
    distance: ObjectDistance | None
    #: the plan's acceptance test of the grasps it returns (None: none), and those it refused
    accept: Accept | None = None
    #: the holding score the plan chooses by (None: it chooses by fit)
    score: HoldScore | None = None
    unheld: list[Grasp] = field(default_factory=list)
    #: refused grasps whose neighbourhoods (contacts within ``distinct_distance``) a search
    #: for a held grasp treats as taken (:func:`tipforge.planner.plan`, once all were refused)
    excluded: list[Grasp] = field(default_factory=list)
    #: the centres those searches drew
    drawn: list[Centre] = field(default_factory=list)
    #: what a sensor saw, on a perceived object (:mod:`tipforge.perception`): the mesh is then
    #: the space that may be occupied, and a contact counts only on observed points
    observed: Observed | None = None


#: A test of grasps the planner is about to return (True: it may return the grasp): the
#: public tipforge.plan passes the stability model's rest pose (tipforge.stability.Holding).
Accept = Callable[[list["Grasp"]], list[bool]]
#: How much each grasp holds (N, capped; 0 without a rest pose): the realistic planner chooses
#: by it (tipforge.plan passes the stability model's, tipforge.stability.Holding.forces).
HoldScore = Callable[[list["Grasp"]], list[float]]


@lru_cache(maxsize=32)
def screening_fingertip(points: bytes, count: int, half: tuple[float, float, float],
                        voxel: float) -> Fingertip:
    """A :class:`Fingertip` from its discretised surface (cached: a pipeline plans one design
    against many objects, and a screening table costs about 0.2 s to build)."""
    pts = np.frombuffer(points, dtype=np.float64).reshape(count, 3)
    # leafsize 32: measured 1.4x faster than the default 16 for points off the surface
    target = DifferenceTarget(pts, leafsize=32)
    table = None if target.level is not None else HeightTable(target, half, voxel)
    return Fingertip(target=target, table=table)


def check_design(design: Design, name: str) -> Design:
    if not isinstance(design, Design):
        raise PlannerError(f"Expected {name} to be a fingertip Design, got {type(design).__name__}")
    bezier.check_control(design.control)
    return design


def prepare(mesh: trimesh.Trimesh, tip_a: Design, tip_b: Design, params: PlannerParams,
            rng: np.random.Generator, frame: ArrayLike | None,
            accept: Accept | None = None, observed: Observed | None = None,
            score: HoldScore | None = None) -> Scene:
    """The object ``mesh`` prepared for planning. With ``observed`` the points are those seen
    (not samples of the mesh, which is then the space that may be occupied) and the centre of
    mass is taken at their centroid (the unseen side's mass is unknown)."""
    check_mesh(mesh)
    a = check_design(tip_a, "tip_a")
    b = check_design(tip_b, "tip_b")
    if a.tip != b.tip:
        raise PlannerError(f"Expected both fingertips to have the same pad box (the contact-area "
                           f"extraction box), got {a.tip} and {b.tip}")
    if observed is None:
        cloud = sample_surface(mesh, params.density, rng)
    else:
        cloud = observed.area_cloud
        params = perceived_params(params)
    r = np.eye(3) if frame is None else np.asarray(frame, dtype=np.float64)
    if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-9):
        raise PlannerError(f"Expected the search frame to be a rotation matrix, got {r.tolist()}")
    hx, hy, hz = (float(h) for h in a.tip.half_extents)
    tips = []
    for d in (a, b):
        pts = np.ascontiguousarray(bezier.discretise(d.control, params.resolution))
        tips.append(screening_fingertip(pts.tobytes(), len(pts), (hx, hy, hz), SCREEN_VOXEL))
    tree = cKDTree(cloud.points)
    rays = RayScene(mesh)
    g = params.gripper
    return Scene(mesh=mesh, cloud=cloud, tree=tree, rays=rays,
                  matching=Matching(cloud=cloud, tree=tree, tip=a.tip, tips=(tips[0], tips[1]),
                                    min_points=params.min_points),
                  params=params, frame=r,
                  com=(centre_of_mass(mesh) if observed is None
                       else observed.cloud.points.mean(axis=0)),
                  standoffs=(0.0, 0.0) if g is None else (g.standoff(a), g.standoff(b)),
                  distance=None if g is None else ObjectDistance(
                      rays, bool(mesh.is_watertight and mesh.is_winding_consistent)),
                  accept=accept, score=score, observed=observed)


def perceived_params(params: PlannerParams) -> PlannerParams:
    """The planner's parameters on a perceived object: the tolerance a gripper's body may touch
    the object by is narrowed by ``PERCEIVED_MARGIN`` (at least ``collision.CELL_MIN``, the
    finest the check resolves): the solid is known only to within its reconstruction's error,
    and a grasp the search accepts at the edge of the tolerance on the solid would reach past
    it on the true object; and ``PERCEIVED_CENTRES_FACTOR`` times the centres are ranked."""
    g = params.gripper
    if g is None:
        return params
    tolerance = max(CELL_MIN, g.tolerance - PERCEIVED_MARGIN)
    return replace(params, gripper=replace(g, tolerance=min(g.tolerance, tolerance)),
                   centres=PERCEIVED_CENTRES_FACTOR * params.centres)


#: The realistic mode ranks this many times its ``centres`` on a perceived object: 2. Its
#: medial centres are proposed from the observed sides only, and spread to their extremes by
#: farthest-point sampling; on two views of the YCB sugar box 8 centres found a 4.7 mm grasp
#: where the mesh's 8 found 0.11 mm, 16 found 0.13 mm (bench/perception.py measures all 16
#: shared meshes).
PERCEIVED_CENTRES_FACTOR = 2
#: How much of the gripper's tolerance a perceived solid's error takes (m): 0.5 mm. The carved
#: surface lies within 0.1 mm of the observed points (median on a box; marching cubes of the
#: signed range difference) but rounds an edge it saw by up to about a millimetre; the
#: benchmark (bench/perception.py) measures the share of plans free on the truth it leaves.
PERCEIVED_MARGIN = 0.0005


# --- contact pairs and their feasibility ---------------------------------------------------------

def contact_pairs(scene: Scene, centre: FloatArray, lines: Any) -> ContactPairs:
    p = scene.params
    find = outermost_pairs if p.crossings == "outermost" else solid_pairs
    return find(scene.rays, scene.tree, scene.cloud, centre, lines, p.normal_radius,
                bool(scene.mesh.is_winding_consistent))


def observed_pairs(scene: Scene, lines: Any, pairs: ContactPairs) -> ContactPairs:
    """On a perceived object, the pairs whose two contacts lie on observed surface, each moved
    along its line onto the observed points (:func:`tipforge.perception.observed_contacts`);
    on a mesh, ``pairs``."""
    if scene.observed is None or len(pairs) == 0:
        return pairs
    d = lines.d[pairs.line]
    first = observed_contacts(scene.observed, pairs.c1, d)
    second = observed_contacts(scene.observed, pairs.c2, d)
    keep = first.observed & second.observed
    return ContactPairs(line=pairs.line[keep], c1=first.points[keep], c2=second.points[keep],
                        n1=pairs.n1[keep], n2=pairs.n2[keep])


def gripper_opening(scene: Scene, pairs: ContactPairs) -> tuple[FloatArray, FloatArray]:
    """Per pair: what the gripper opens to (the blade gap with a gripper, ``|c1 - c2|``
    without) and how far inside its limits that is (negative: outside)."""
    p, width = scene.params, pairs.width
    if p.gripper is None:
        return width, np.minimum(width - p.omega1, p.omega2 - width)
    g = p.gripper
    gap = width + scene.standoffs[0] + scene.standoffs[1] + 2 * g.base.base_thickness
    lo, hi = g.opening_limits()
    return gap, np.minimum(gap - lo, hi - gap)


def feasible_pairs(scene: Scene, pairs: ContactPairs) -> np.ndarray:
    """(p,) bool: the opening fits (eq. 11's Ω1..Ω2, or the gripper's limits with its margin)
    and the contacts are antipodal (eq. 11's ε, or the friction cone of μ)."""
    p = scene.params
    _, margin = gripper_opening(scene, pairs)
    if p.antipodal == "epsilon":
        anti = np.linalg.norm(pairs.n1 + pairs.n2, axis=1) <= p.epsilon
    else:
        anti = friction_cone(pairs, p.mu)
    if p.gripper is None and p.antipodal == "epsilon":
        return eq11(pairs, p.omega1, p.omega2, p.epsilon)
    return (margin >= 0) & anti


# --- the gripper's check --------------------------------------------------------------------------

class Collisions:
    """The gripper's check of a level's scored candidates, by candidate index (k = p·T + q) and
    finger swap; the clearance of each tested candidate is kept."""

    def __init__(self, scene: Scene, level: Level) -> None:
        self.scene, self.level = scene, level
        self.clearance: dict[int, float] = {}
        self.accepted: dict[int, bool] = {}

    def free(self, index: np.ndarray, swapped: np.ndarray) -> np.ndarray:
        scene, level, t = self.scene, self.level, len(self.level.ts)
        p, q = index // t, index % t
        spec, dist = scene.params.gripper, scene.distance
        if spec is None or dist is None:  # only the realistic mode, which has both, asks
            raise RuntimeError("planner: the gripper's check needs a gripper and a distance")
        s_a, s_b = scene.standoffs
        out = collision_free(spec, dist, level.pairs.c1[p], level.pairs.c2[p],
                             level.pointing[p, q], np.where(swapped, s_b, s_a),
                             np.where(swapped, s_a, s_b), scene.matching.tip,
                             clearance_of=False)
        for k, c, ok in zip(index, out.clearance, out.free, strict=True):
            self.clearance[int(k)] = float(c)
            self.accepted[int(k)] = bool(ok)
        if not scene.excluded:
            return out.free
        # the gripper's verdict stays the candidate's; the search passes over refused places
        return out.free & ~near_grasps(scene.excluded, level.pairs.c1[p], level.pairs.c2[p],
                                       scene.params.distinct_distance)


def pair_distances(c1: FloatArray, c2: FloatArray, d1: FloatArray, d2: FloatArray
                   ) -> FloatArray:
    """(n, m) float: how far contact pairs ``c1``, ``c2`` (n, 3) lie from pairs ``d1``, ``d2``
    (m, 3), the farther of the two contacts, either way round (the fingers are a pair)."""
    a, b = np.asarray(c1)[:, None], np.asarray(c2)[:, None]  # (n, 1, 3)
    e, f = np.asarray(d1)[None], np.asarray(d2)[None]        # (1, m, 3)
    same = np.maximum(np.linalg.norm(a - e, axis=2), np.linalg.norm(b - f, axis=2))
    flipped = np.maximum(np.linalg.norm(a - f, axis=2), np.linalg.norm(b - e, axis=2))
    return np.minimum(same, flipped)


def near_grasps(grasps: list[Grasp], c1: FloatArray, c2: FloatArray, distance: float
                ) -> np.ndarray:
    """(n,) bool: whether contacts ``c1``, ``c2`` (n, 3) lie within ``distance`` of some grasp
    of ``grasps``' contacts (:func:`pair_distances`)."""
    apart = pair_distances(c1, c2, np.array([g.c1 for g in grasps]),
                           np.array([g.c2 for g in grasps]))
    return np.asarray((apart < distance).any(axis=1))


# --- one level ------------------------------------------------------------------------------------

def cast_level(scene: Scene, centre: Centre, alphas: FloatArray, betas: FloatArray,
               ts: FloatArray, counts: dict[str, int] | None = None) -> tuple[Level, int]:
    """The feasible candidates of a level, and the number of lines cast; ``counts`` gains the
    pairs dropped for a contact where no point was seen (``unobserved``)."""
    lines = level_lines(centre.frame, alphas, betas)
    found = contact_pairs(scene, centre.point, lines)
    pairs = observed_pairs(scene, lines, found)
    if counts is not None:
        counts["unobserved"] += len(found) - len(pairs)
    pairs = pairs.select(feasible_pairs(scene, pairs))
    return level_candidates(lines, pairs, ts, centre.point), len(lines)


def candidate_grasp(scene: Scene, level: Level, k: int, parts: FloatArray, objective: float,
                    checker: Collisions | None) -> Grasp:
    """Candidate ``k`` (pair k // T, pointing k % T) as a Grasp."""
    t = len(level.ts)
    p, q = k // t, k % t
    ga1, gb2, ga2, gb1 = (float(x) for x in parts)
    cost1, cost2 = ga1 + gb2, ga2 + gb1
    swapped = cost2 < cost1
    line = int(level.pairs.line[p])
    single = level.pairs.select(np.array([p]))
    opening, margin = gripper_opening(scene, single)
    s_a, s_b = scene.standoffs
    return Grasp(cost=min(cost1, cost2), objective=float(objective),
                 alpha=float(level.lines.alpha[line]), beta=float(level.lines.beta[line]),
                 t=float(level.ts[q]), c1=level.pairs.c1[p].copy(), c2=level.pairs.c2[p].copy(),
                 n1=level.pairs.n1[p].copy(), n2=level.pairs.n2[p].copy(),
                 pointing=level.pointing[p, q].copy(), swapped=bool(swapped),
                 gamma_a=ga2 if swapped else ga1, gamma_b=gb1 if swapped else gb2,
                 centre=level.centre.copy(),
                 com_distance=float(axis_distance(single, scene.com)[0]),
                 opening=float(opening[0]), opening_margin=float(margin[0]),
                 standoff1=s_b if swapped else s_a, standoff2=s_a if swapped else s_b,
                 tip=scene.matching.tip,
                 collision_free=None if checker is None else checker.accepted.get(k),
                 clearance=None if checker is None else checker.clearance.get(k))


def level_grid(params: PlannerParams, star: tuple[float, float, float], level: int,
               iterations: int, pointings: int | None = None
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The α, β and t samples of a level around the best so far (Algorithm 2 lines 3-5);
    ``pointings`` t samples (default ``iterations``). With the gripper's bodies (the realistic
    mode), a whole turn of t (level 1) is sampled at the multiple of four nearest that count:
    the quarter turns of the search frame are then on the grid, as an odd α, β grid puts the
    frame's axes on the line grid. A gripper with little clearance executes a grasp only
    within a few degrees of them on an axis-aligned object (a 50 mm box in Baxter's 88 mm
    opening): nine pointings over a turn missed them, and the central grasp was lost."""
    shrink = float(params.kappa) ** level
    a, b, t = star
    count = iterations if pointings is None else pointings
    if level == 0 and params.gripper is not None:
        count = 4 * max(1, int(count / 4 + 0.5))  # halves up (round() sends them to even)
    return (np.linspace(a - np.pi / (2 * shrink), a + np.pi / (2 * shrink), iterations),
            np.linspace(b - np.pi / (2 * shrink), b + np.pi / (2 * shrink), iterations),
            pointing_grid(t, np.pi / shrink, count))


def new_counts() -> dict[str, int]:
    return {"lines": 0, "feasible_lines": 0, "evaluated": 0, "scored": 0, "pruned": 0,
            "rejected": 0, "unobserved": 0}

