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
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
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
from tipforge.checks import FloatArray, check_points
from tipforge.contact import SCREEN_VOXEL, DifferenceTarget, HeightTable, TipShape
from tipforge.defaults import MAX_PLANNER_ITERATIONS, MIN_AREA_POINTS, MU, SAMPLING_DENSITY
from tipforge.errors import TipforgeError
from tipforge.fingertip import DEFAULT_RESOLUTION, Design
from tipforge.gripper import GripperSpec, ObjectDistance, collision_free
from tipforge.matching import METHODS, Fingertip, Matching, Scores, screened_best
from tipforge.rays import RayScene
from tipforge.sampling import PointCloud, centre_of_mass, check_mesh, sample_surface

CENTRE_MODES = ("centroid", "spread")
#: Most widening rounds (PlannerParams.widen): there are two kinds of round.
MAX_WIDEN = 2
CROSSINGS = ("outermost", "solid")
ANTIPODAL = ("epsilon", "friction")


class PlannerError(TipforgeError):
    """Bad input to the planner."""


@dataclass(frozen=True)
class PlannerParams:
    """Parameters of the planner; the paper gives no numbers, so each default says why.

    iterations
        ``iter``: samples per range per level. 16 gives 12° steps on level 1 over α and β
        (a 20 mm pad on a 5 cm object spans ~20°) and 22.5° steps in t.
    kappa
        Range reduction per level (``κ ∈ N``): 2 halves the ranges, so level l's range still
        covers two of level l-1's steps around the best.
    levels
        ``L``: 3 levels reach 3° steps in α, β, finer than a pad's tolerance to misplacement.
    gripper
        The gripper (:class:`tipforge.gripper.GripperSpec`, default Baxter's electric gripper):
        its opening limits and bodies. None: no body, and eq. 11's ``omega1``, ``omega2`` bound
        ``|c1 - c2|`` (the paper's mode).
    omega1, omega2
        Eq. 11's opening range without a gripper: 5 mm (the closed fingers' pads must not
        touch) to 100 mm (the 0-10 cm opening of Baxter's electric parallel gripper).
    crossings
        ``"solid"`` (default): every pair of line crossings that bounds solid material;
        ``"outermost"``: the two outermost intersections (Algorithm 2).
    antipodal, epsilon, mu
        ``"friction"`` (default): the grasp axis inside both friction cones of ``mu``
        (``defaults.MU``, the stability model's friction too); ``"epsilon"``: eq. 11's
        ``|n1 + n2| ≤ ε``, ε = 0.25 (normals within ~14° of opposition, ``2 sin(θ/2) = ε``).
    centre_mode, centres, refine_centres, centre_radius
        ``"spread"`` (default): ``centres`` = 8 candidate centres, the centre of mass and the
        rest spread over the object's medial structure (midpoints of inward rays from surface
        points, farthest-point sampled); each is ranked by a coarse first level (``iter / 2``
        samples per range) and the best ``refine_centres`` = 2 get the full search.
        ``"centroid"``: ``centres`` sampled uniformly within ``centre_radius`` = 5 mm of the
        point cloud's centroid ("a small range around the geometric center"), one in the paper.
    com_weight
        Weight (m² of γ per m² of distance) of the squared distance from the centre of mass to
        the grasp axis in the objective: 1.6e-3 makes an axis 25 mm from the centre of mass
        cost as much as 1 mm² of eq. 12 (an RMS height error of 0.7 mm per finger), so a good
        match is not traded for a few millimetres, and among equal matches the grasp nearest
        the centre of mass wins (gravity's torque about the contacts grows with the distance).
    density
        Samples per m² of the object's point cloud (``defaults.SAMPLING_DENSITY``).
    normal_radius
        Contact normals average the sampled normals within 3 mm of the hit: wide enough to give
        the bisector on an edge, small against the 10 mm half-pad so faces keep their normal.
    resolution
        Discretisation of each fingertip surface (the fingertip module's default, 64 × 64).
    top_k, distinct_distance
        Distinct best grasps returned besides the best: their contacts differ by at least 10 mm.
    min_points
        Fewest points per contact area (``defaults.MIN_AREA_POINTS``); sparser candidates are
        skipped.
    widen
        Rounds of widening when level 1 finds no grasp the gripper can execute from any centre
        (a thin wall or a rim reached only through a narrow window of approach directions):
        round 1 searches the same centres with twice the pointings t (a rim's or a wall's
        narrow window of approach directions), round 2 adds ``centres`` further medial centres
        and a grid of lines twice as fine (``2 (iter - 1) + 1`` samples per range: every earlier
        line and those between). 2 by default; past it the plan is
        infeasible and says that the budget was spent (``GraspPlan.note``). The paper's mode
        has none (Algorithm 2 stops after its levels).
    """

    iterations: int = 16
    kappa: float = 2.0
    levels: int = 3
    gripper: GripperSpec | None = field(default_factory=GripperSpec)
    omega1: float = 0.005
    omega2: float = 0.100
    crossings: str = "solid"
    antipodal: str = "friction"
    epsilon: float = 0.25
    mu: float = MU
    centre_mode: str = "spread"
    centres: int = 8
    refine_centres: int = 2
    centre_radius: float = 0.005
    com_weight: float = 1.6e-3
    density: float = SAMPLING_DENSITY
    normal_radius: float = 0.003
    resolution: tuple[int, int] = DEFAULT_RESOLUTION
    top_k: int = 5
    distinct_distance: float = 0.010
    min_points: int = MIN_AREA_POINTS
    widen: int = 2

    @classmethod
    def paper(cls, **overrides: Any) -> PlannerParams:
        """Algorithm 2 to the letter: one centre near the centroid, the outermost intersections,
        eq. 11 and no gripper (Fig 10/11)."""
        values: dict[str, Any] = {"gripper": None, "crossings": "outermost",
                                  "antipodal": "epsilon", "centre_mode": "centroid",
                                  "centres": 1, "com_weight": 0.0, "widen": 0}
        return cls(**{**values, **overrides})

    @property
    def mode(self) -> str:
        """"paper" when every setting is Algorithm 2's (:meth:`paper`), else "realistic"."""
        paper = (self.gripper is None and self.crossings == "outermost"
                 and self.antipodal == "epsilon" and self.centre_mode == "centroid"
                 and self.com_weight == 0 and self.widen == 0)
        return "paper" if paper else "realistic"

    def __post_init__(self) -> None:
        if int(self.iterations) != self.iterations or not (
                2 <= self.iterations <= MAX_PLANNER_ITERATIONS):
            raise PlannerError(f"Expected iterations (iter) ≥ 2 and ≤ {MAX_PLANNER_ITERATIONS} "
                               f"(defaults.MAX_PLANNER_ITERATIONS: the work grows as iter³), "
                               f"got {self.iterations!r}")
        if not self.kappa >= 1:
            raise PlannerError(f"Expected kappa (κ) ≥ 1, got {self.kappa!r}")
        if int(self.levels) != self.levels or self.levels < 1:
            raise PlannerError(f"Expected levels (L) ≥ 1, got {self.levels!r}")
        if not 0 <= self.omega1 <= self.omega2:
            raise PlannerError(f"Expected 0 ≤ omega1 (Ω1) ≤ omega2 (Ω2), got Ω1 = "
                               f"{self.omega1!r}, Ω2 = {self.omega2!r}")
        if not self.epsilon >= 0:
            raise PlannerError(f"Expected epsilon (ε) ≥ 0, got {self.epsilon!r}")
        if not (np.isfinite(self.mu) and self.mu >= 0):
            raise PlannerError(f"Expected mu (μ) ≥ 0, got {self.mu!r}")
        for name, allowed in (("crossings", CROSSINGS), ("antipodal", ANTIPODAL),
                              ("centre_mode", CENTRE_MODES)):
            if getattr(self, name) not in allowed:
                raise PlannerError(f"Expected {name} in {', '.join(map(repr, allowed))}, got "
                                   f"{getattr(self, name)!r}")
        for name in ("centres", "refine_centres"):
            v = getattr(self, name)
            if int(v) != v or v < 1:
                raise PlannerError(f"Expected {name} ≥ 1, got {v!r}")
        if int(self.widen) != self.widen or not 0 <= self.widen <= MAX_WIDEN:
            raise PlannerError(f"Expected widen in 0..{MAX_WIDEN} rounds, got {self.widen!r}")
        for name in ("centre_radius", "normal_radius", "distinct_distance", "com_weight"):
            if not getattr(self, name) >= 0:
                raise PlannerError(f"Expected {name} ≥ 0, got {getattr(self, name)!r}")
        if not self.density > 0:
            raise PlannerError(f"Expected density > 0, got {self.density!r}")
        if self.gripper is not None and not isinstance(self.gripper, GripperSpec):
            raise PlannerError(f"Expected gripper to be a GripperSpec or None, got "
                               f"{type(self.gripper).__name__}")

    def as_dict(self) -> dict[str, Any]:
        return {**asdict(self), "mode": self.mode}


@dataclass(frozen=True)
class Grasp:
    """One candidate grasp.

    ``cost`` is eq. 12 (m², both fingers' γ); ``objective`` adds the centre-of-mass term;
    ``swapped`` means tip a is on c2; ``gamma_a``/``gamma_b`` each tip's γ at its contact.
    ``com_distance`` is the distance (m) from the object's centre of mass to the grasp axis.
    ``opening`` is what the gripper opens to: the gap between its finger blades with a gripper,
    ``|c1 - c2|`` without; ``opening_margin`` how far it stays inside the limits (m).
    ``standoff1``/``standoff2``: distance from each contact to the rigid base behind its pad.
    ``collision_free``: the gripper's check accepted the grasp (None: no gripper, or not
    checked); ``clearance`` a certified lower bound of the object's distance to the gripper's
    rigid bodies (negative: it reaches into them, by at most the gripper's tolerance when
    accepted).
    """

    cost: float
    objective: float
    alpha: float
    beta: float
    t: float
    c1: FloatArray
    c2: FloatArray
    n1: FloatArray
    n2: FloatArray
    pointing: FloatArray
    swapped: bool
    gamma_a: float
    gamma_b: float
    centre: FloatArray
    com_distance: float
    opening: float
    opening_margin: float
    standoff1: float
    standoff2: float
    tip: TipShape
    collision_free: bool | None = None
    clearance: float | None = None


@dataclass(frozen=True)
class GraspPlan:
    """The planner's answer for one object and fingertip pair.

    ``best`` is the grasp of least objective (None when ``feasible`` is False). ``levels``
    holds per level: lines cast, contact pairs that passed the feasibility tests
    (``feasible_lines``), candidates (pairs × t, ``evaluated``), candidates with enough points
    (``scored``), candidates not scored exactly (``pruned``: skipped by the exact method's bound
    or left behind by the screen) and candidates the gripper's check rejected (``rejected``).
    ``searched`` holds each level's contacts of feasible pairs (Fig 5); ``top`` the best
    distinct grasps among the candidates scored exactly (collision-free with a gripper);
    ``centres`` every candidate centre, ``searched_centres`` those whose first level was
    searched in full.
    ``com`` is the object's centre of mass (uniform density; the surface's area centroid where
    the mesh is not closed). ``widened`` counts the widening rounds the search needed
    (:attr:`PlannerParams.widen`); ``note`` says how the search ended when that is news: a
    grasp found only by widening, or why there is none (no contact pair passed the feasibility
    tests on any line cast, or every candidate collided with the gripper until the widening
    budget was spent).
    """

    feasible: bool
    best: Grasp | None
    top: tuple[Grasp, ...]
    levels: tuple[dict[str, int], ...]
    searched: tuple[FloatArray, ...]
    centres: FloatArray
    searched_centres: FloatArray
    com: FloatArray
    seconds: float
    method: str
    mode: str
    gripper: str | None
    widened: int = 0
    note: str = ""

    @property
    def cost(self) -> float:
        """The best grasp's cost (eq. 12, m²); infinite when there is no feasible grasp."""
        return float("inf") if self.best is None else self.best.cost


@dataclass(frozen=True)
class Centre:
    """A grasp centre and the frame its lines' spherical angles refer to (``d(0, 0)`` is the
    frame's first axis)."""

    point: FloatArray
    frame: FloatArray


@dataclass(frozen=True)
class _Scene:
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
    unheld: list[Grasp] = field(default_factory=list)


#: A test of grasps the planner is about to return (True: it may return the grasp): the
#: evaluate stage passes the stability model's rest pose (tipforge.stability.Holding).
Accept = Callable[[list["Grasp"]], list[bool]]


@lru_cache(maxsize=32)
def _fingertip(points: bytes, count: int, half: tuple[float, float, float],
               voxel: float) -> Fingertip:
    """A :class:`Fingertip` from its discretised surface (cached: a pipeline plans one design
    against many objects, and a screening table costs about 0.2 s to build)."""
    pts = np.frombuffer(points, dtype=np.float64).reshape(count, 3)
    # leafsize 32: measured 1.4x faster than the default 16 for points off the surface
    target = DifferenceTarget(pts, leafsize=32)
    table = None if target.level is not None else HeightTable(target, half, voxel)
    return Fingertip(target=target, table=table)


def _check_design(design: Design, name: str) -> Design:
    if not isinstance(design, Design):
        raise PlannerError(f"Expected {name} to be a fingertip Design, got {type(design).__name__}")
    bezier.check_control(design.control)
    return design


def _prepare(mesh: trimesh.Trimesh, tip_a: Design, tip_b: Design, params: PlannerParams,
             rng: np.random.Generator, frame: ArrayLike | None,
             accept: Accept | None = None) -> _Scene:
    check_mesh(mesh)
    a = _check_design(tip_a, "tip_a")
    b = _check_design(tip_b, "tip_b")
    if a.tip != b.tip:
        raise PlannerError(f"Expected both fingertips to have the same pad box (the contact-area "
                           f"extraction box), got {a.tip} and {b.tip}")
    cloud = sample_surface(mesh, params.density, rng)
    r = np.eye(3) if frame is None else np.asarray(frame, dtype=np.float64)
    if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-9):
        raise PlannerError(f"Expected the search frame to be a rotation matrix, got {r.tolist()}")
    hx, hy, hz = (float(h) for h in a.tip.half_extents)
    tips = []
    for d in (a, b):
        pts = np.ascontiguousarray(bezier.discretise(d.control, params.resolution))
        tips.append(_fingertip(pts.tobytes(), len(pts), (hx, hy, hz), SCREEN_VOXEL))
    tree = cKDTree(cloud.points)
    rays = RayScene(mesh)
    g = params.gripper
    return _Scene(mesh=mesh, cloud=cloud, tree=tree, rays=rays,
                  matching=Matching(cloud=cloud, tree=tree, tip=a.tip, tips=(tips[0], tips[1]),
                                    min_points=params.min_points),
                  params=params, frame=r, com=centre_of_mass(mesh),
                  standoffs=(0.0, 0.0) if g is None else (g.standoff(a), g.standoff(b)),
                  distance=None if g is None else ObjectDistance(
                      rays, bool(mesh.is_watertight and mesh.is_winding_consistent)),
                  accept=accept)


# --- contact pairs and their feasibility ---------------------------------------------------------

def _pairs(scene: _Scene, centre: FloatArray, lines: Any) -> ContactPairs:
    p = scene.params
    find = outermost_pairs if p.crossings == "outermost" else solid_pairs
    return find(scene.rays, scene.tree, scene.cloud, centre, lines, p.normal_radius,
                bool(scene.mesh.is_winding_consistent))


def _opening(scene: _Scene, pairs: ContactPairs) -> tuple[FloatArray, FloatArray]:
    """Per pair: what the gripper opens to (the blade gap with a gripper, ``|c1 - c2|``
    without) and how far inside its limits that is (negative: outside)."""
    p, width = scene.params, pairs.width
    if p.gripper is None:
        return width, np.minimum(width - p.omega1, p.omega2 - width)
    g = p.gripper
    gap = width + scene.standoffs[0] + scene.standoffs[1] + 2 * g.base.base_thickness
    lo, hi = g.opening_limits()
    return gap, np.minimum(gap - lo, hi - gap)


def feasible_pairs(scene: _Scene, pairs: ContactPairs) -> np.ndarray:
    """(p,) bool: the opening fits (eq. 11's Ω1..Ω2, or the gripper's limits with its margin)
    and the contacts are antipodal (eq. 11's ε, or the friction cone of μ)."""
    p = scene.params
    _, margin = _opening(scene, pairs)
    if p.antipodal == "epsilon":
        anti = np.linalg.norm(pairs.n1 + pairs.n2, axis=1) <= p.epsilon
    else:
        anti = friction_cone(pairs, p.mu)
    if p.gripper is None and p.antipodal == "epsilon":
        return eq11(pairs, p.omega1, p.omega2, p.epsilon)
    return (margin >= 0) & anti


# --- the gripper's check --------------------------------------------------------------------------

class _Collisions:
    """The gripper's check of a level's scored candidates, by candidate index (k = p·T + q) and
    finger swap; the clearance of each tested candidate is kept."""

    def __init__(self, scene: _Scene, level: Level) -> None:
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
        return out.free


# --- one level ------------------------------------------------------------------------------------

def _level(scene: _Scene, centre: Centre, alphas: FloatArray, betas: FloatArray,
           ts: FloatArray) -> tuple[Level, int]:
    """The feasible candidates of a level, and the number of lines cast."""
    lines = level_lines(centre.frame, alphas, betas)
    pairs = _pairs(scene, centre.point, lines)
    pairs = pairs.select(feasible_pairs(scene, pairs))
    return level_candidates(lines, pairs, ts, centre.point), len(lines)


def _grasp(scene: _Scene, level: Level, k: int, parts: FloatArray, objective: float,
           checker: _Collisions | None) -> Grasp:
    """Candidate ``k`` (pair k // T, pointing k % T) as a Grasp."""
    t = len(level.ts)
    p, q = k // t, k % t
    ga1, gb2, ga2, gb1 = (float(x) for x in parts)
    cost1, cost2 = ga1 + gb2, ga2 + gb1
    swapped = cost2 < cost1
    line = int(level.pairs.line[p])
    single = level.pairs.select(np.array([p]))
    opening, margin = _opening(scene, single)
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


@dataclass(frozen=True)
class _LevelResult:
    """One level's exactly scored candidates as Grasps (index order), its best, and the
    contacts of its feasible pairs."""

    grasps: tuple[Grasp, ...]
    best: Grasp | None
    searched: FloatArray


def _run_level(scene: _Scene, method: str, centre: Centre, grid: tuple[FloatArray, ...],
               bound: float, counts: dict[str, int]) -> _LevelResult:
    level, n_lines = _level(scene, centre, *grid)
    counts["lines"] += n_lines
    counts["feasible_lines"] += len(level.pairs)
    penalty = scene.params.com_weight * axis_distance(level.pairs, scene.com) ** 2
    checker = _Collisions(scene, level) if scene.params.gripper is not None else None
    scores: Scores = METHODS[method](scene.matching, level, penalty,
                                     None if checker is None else checker.free, bound, counts)
    grasps = tuple(_grasp(scene, level, int(k), scores.parts[i], float(scores.objective[i]),
                          checker) for i, k in enumerate(scores.index))
    best = None if scores.best is None else grasps[scores.best]
    searched = np.concatenate([level.pairs.c1, level.pairs.c2])
    return _LevelResult(grasps=grasps, best=best, searched=searched)


def _grid(params: PlannerParams, star: tuple[float, float, float], level: int,
          iterations: int, pointings: int | None = None
          ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The α, β and t samples of a level around the best so far (Algorithm 2 lines 3-5);
    ``pointings`` t samples (default ``iterations``)."""
    shrink = float(params.kappa) ** level
    a, b, t = star
    return (np.linspace(a - np.pi / (2 * shrink), a + np.pi / (2 * shrink), iterations),
            np.linspace(b - np.pi / (2 * shrink), b + np.pi / (2 * shrink), iterations),
            pointing_grid(t, np.pi / shrink, iterations if pointings is None else pointings))


@dataclass(frozen=True)
class _Search:
    """The hierarchy from one centre: every exactly scored candidate and the best."""

    best: Grasp | None
    grasps: list[Grasp]
    searched: list[FloatArray]
    centres: list[Centre]


def _search(scene: _Scene, method: str, centres: list[Centre], counts: list[dict[str, int]],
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
        result = _run_level(scene, method, centre, _grid(p, (0.0, 0.0, 0.0), 0, *first),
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
                            _grid(p, (best.alpha, best.beta, best.t), level, int(p.iterations)),
                            best.objective, counts[level])
        grasps.extend(result.grasps)
        level_pts.append(result.searched)
        # strict improvement, in (α, β, t) order: Algorithm 2 line 18
        if result.best is not None and result.best.objective < best.objective:
            best = result.best
    return _Search(best=best, grasps=grasps, searched=level_pts, centres=used)


# --- grasp centres --------------------------------------------------------------------------------

def _centroid_centres(cloud: PointCloud, params: PlannerParams, frame: FloatArray,
                      rng: np.random.Generator) -> FloatArray:
    """Centres uniform in a ball of ``centre_radius`` around the cloud's centroid; the offsets
    are drawn in the search frame, so a rigid motion of the scene moves them rigidly."""
    direction = rng.normal(size=(params.centres, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = params.centre_radius * rng.random(params.centres) ** (1 / 3)
    return cloud.points.mean(axis=0) + (direction * radius[:, None]) @ frame.T


#: Surface points whose inward rays propose medial centres (the midpoints of their chords).
MEDIAL_PROPOSALS = 256


def chord_frame(direction: FloatArray, reference: FloatArray) -> FloatArray:
    """A rotation whose first axis is ``direction``, completed from the axes of ``reference``
    (its z, or its y where z is nearly parallel), so a rigid motion of the scene turns it
    rigidly."""
    x = direction / np.linalg.norm(direction)
    helper = reference[:, 2] if abs(float(x @ reference[:, 2])) < 0.9 else reference[:, 1]
    z = helper - (helper @ x) * x
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def medial_centres(scene: _Scene, count: int, rng: np.random.Generator,
                   chosen: list[Centre] | None = None) -> list[Centre]:
    """``count`` grasp centres spread through the object: its centre of mass (in the search
    frame), then points of its medial structure, each the midpoint of the chord from a surface
    point along its inward normal to the next crossing (inside a wall, in a tube's core), chosen
    by farthest-point sampling so they cover the object's parts rather than cluster. A medial
    centre's lines are swept around its chord (``d(0, 0)``), where the material is antipodal
    across a wall. With ``chosen`` (centres already searched), ``count`` further centres
    farthest from them."""
    cloud = scene.cloud
    pick = rng.choice(len(cloud), size=min(MEDIAL_PROPOSALS, len(cloud)), replace=False)
    pts, nrm = cloud.points[pick], cloud.normals[pick]
    inward = -nrm
    face, hit, _ = scene.rays.first_hits(pts + 1e-6 * inward, inward)
    ok = face >= 0
    # a chord longer than the widest opening crosses material no gripper closes on along it
    # (a rim seen from its top runs down the whole wall)
    ok[ok] &= np.linalg.norm(hit[ok] - pts[ok], axis=1) <= _widest_opening(scene)
    proposals, chords = 0.5 * (pts[ok] + hit[ok]), inward[ok]
    before = list(chosen or [Centre(point=scene.com, frame=scene.frame)])
    out = [] if chosen else list(before)
    if len(proposals):
        nearest = np.min(np.linalg.norm(proposals[:, None, :]
                                        - np.array([c.point for c in before])[None], axis=2),
                         axis=1)
        while len(out) < count:
            j = int(np.argmax(nearest))
            if nearest[j] <= 0:
                break
            out.append(Centre(point=proposals[j], frame=chord_frame(chords[j], scene.frame)))
            nearest = np.minimum(nearest, np.linalg.norm(proposals - proposals[j], axis=1))
    return out


def _widest_opening(scene: _Scene) -> float:
    """The largest distance between contacts the gripper can close on (m)."""
    p = scene.params
    if p.gripper is None:
        return float(p.omega2)
    g = p.gripper
    return float(g.opening_limits()[1] - sum(scene.standoffs) - 2 * g.base.base_thickness)


def _ranked_centres(scene: _Scene, centres: list[Centre]) -> list[Centre]:
    """Every centre ranked by its coarse first level (``iter / 2`` samples per range), on the
    screening measure alone (:func:`tipforge.matching.screened_best`, for every method, so all
    methods search the same centres): by the best screened objective of a candidate the
    gripper's check accepts, then, among centres with none, by how many contact pairs passed
    the feasibility tests (a finer grid may find a grasp the check accepts there)."""
    p = scene.params
    coarse = max(2, int(np.ceil(p.iterations / 2)))
    score, pairs = [], []
    for centre in centres:
        counts = _new_counts()
        level, _ = _level(scene, centre, *_grid(p, (0.0, 0.0, 0.0), 0, coarse))
        penalty = p.com_weight * axis_distance(level.pairs, scene.com) ** 2
        checker = _Collisions(scene, level) if p.gripper is not None else None
        score.append(screened_best(scene.matching, level, penalty,
                                   None if checker is None else checker.free, counts))
        pairs.append(len(level.pairs))
    order = np.lexsort((-np.asarray(pairs), np.asarray(score)))
    return [centres[i] for i in order]


# --- the plan -------------------------------------------------------------------------------------

#: Candidates the top-k list tests for the gripper at most, beyond what the search tested:
#: the list is a convenience beside the best grasp, not worth an unbounded search.
TOP_CHECKS = 64


def _key(g: Grasp) -> tuple[float, ...]:
    return (*g.c1, *g.c2, *g.pointing)


#: Candidates, by objective, among which the top-k list is chosen.
TOP_POOL = 256


def _distinct(scene: _Scene, grasps: list[Grasp], k: int, distance: float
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
        checked = _checked_all(scene, [pool[i] for i in batch])
        held = _held(scene, checked)
        for j, g, ok in zip(batch, checked, held, strict=True):
            pool[j] = g
            if ok and not (chosen and near[j, chosen].any()):
                chosen.append(j)
                alive &= ~near[j]
                if len(chosen) == k:
                    break
    # the search certified the verdicts; the returned grasps get their clearance resolved (the
    # same verdict by construction: tipforge.gripper, "One verdict")
    return tuple(sorted(_with_clearance(scene, [pool[i] for i in chosen]),
                        key=lambda g: g.objective))


def _held(scene: _Scene, grasps: list[Grasp]) -> list[bool]:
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


def _with_clearance(scene: _Scene, grasps: list[Grasp]) -> list[Grasp]:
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


def _checked_all(scene: _Scene, grasps: list[Grasp]) -> list[Grasp]:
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


def _new_counts() -> dict[str, int]:
    return {"lines": 0, "feasible_lines": 0, "evaluated": 0, "scored": 0, "pruned": 0,
            "rejected": 0}


def _centres_searched(scene: _Scene, method: str, centres: ArrayLike | None,
                      gen: np.random.Generator, counts: list[dict[str, int]]
                      ) -> tuple[list[Centre], list[_Search]]:
    """The candidate grasp centres and the searches from them: given or sampled centres each
    get the whole search (Algorithm 2 per centre); medial centres are ranked by a coarse
    search and searched together."""
    params = scene.params
    if centres is not None or params.centre_mode == "centroid":
        points = (check_points(centres, "grasp centres", allow_empty=False)
                  if centres is not None else _centroid_centres(scene.cloud, params,
                                                                scene.frame, gen))
        candidates = [Centre(point=c, frame=scene.frame) for c in points]
        return candidates, [_search(scene, method, [c], counts) for c in candidates]
    candidates = medial_centres(scene, int(params.centres), gen)
    ranked = _ranked_centres(scene, candidates)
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


def widened_grid(iterations: int, round_: int) -> tuple[int, int]:
    """Level 1's samples per α, β range and of t in widening round ``round_``
    (``PlannerParams.widen``): round 1 twice the pointings (the approach directions, where a
    narrow window of a rim or a wall lies), round 2 also every line and one between each two."""
    lines = iterations if round_ < 2 else 2 * (iterations - 1) + 1
    return lines, 2 * iterations


def search_note(params: PlannerParams, best: Grasp | None, rounds: int,
                counts: list[dict[str, int]], centres: int, unheld: int = 0) -> str:
    """How the search ended, when that is news (:attr:`GraspPlan.note`): ``rounds`` of
    widening were needed to find ``best``, grasps the ``accept`` test refused (``unheld``),
    or why none was found."""
    refused = (f"; {unheld} better grasps the gripper executes are not held at rest by the "
               f"pads (the stability model)" if unheld else "")
    if best is not None:
        found = "" if rounds == 0 else (f"found after widening the search ({rounds} of "
                                        f"{params.widen} rounds)")
        return (found + refused).lstrip("; ")
    if unheld:
        return (f"no grasp the pads hold at rest: the {unheld} best grasps the gripper "
                f"executes are each squeezed out under no load (the stability model)")
    lines, pairs = counts[0]["lines"], counts[0]["feasible_lines"]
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


def _final_best(scene: _Scene, best: Grasp | None, top: tuple[Grasp, ...]) -> Grasp | None:
    """The best grasp as returned: the top list's copy of it (its clearance resolved), or it
    with its clearance resolved now; one the ``accept`` test refuses gives way to the best of
    the top list (which holds only grasps it accepts)."""
    if best is None:
        return None
    same = [g for g in top if _key(g) == _key(best)]
    if same:
        return same[0]
    if not _held(scene, [best])[0]:
        return top[0] if top else None
    return _with_clearance(scene, [best])[0]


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
    accept : a test of the grasps about to be returned (the best and its top list); a refused
        best gives way to the next accepted grasp (the evaluate stage passes the stability
        model's rest pose, so the planner returns no grasp the model cannot hold).

    Returns
    -------
    GraspPlan
    """
    t0 = time.perf_counter()
    params = params or PlannerParams()
    if not isinstance(params, PlannerParams):
        raise PlannerError(f"Expected params to be PlannerParams, got {type(params).__name__}")
    if method not in METHODS:
        raise PlannerError(f"Expected method in {', '.join(map(repr, METHODS))}, got {method!r}")
    gen = np.random.default_rng(rng)
    scene = _prepare(mesh, tip_a, tip_b, params, gen, search_frame, accept)
    counts = [_new_counts() for _ in range(params.levels)]
    candidates, found = _centres_searched(scene, method, centres, gen, counts)
    best, everything, searched = _merged(found, params.levels)
    top = _distinct(scene, everything, params.top_k, params.distinct_distance)
    best = _final_best(scene, best, top)
    widened = len(found) - 1 if centres is None and params.centre_mode == "spread" else 0
    note = search_note(params, best, widened, counts, len(candidates), len(scene.unheld))
    return GraspPlan(feasible=best is not None, best=best, top=top, levels=tuple(counts),
                     searched=tuple(np.concatenate(s) if s else np.zeros((0, 3))
                                    for s in searched),
                     centres=np.array([c.point for c in candidates]),
                     searched_centres=np.array([c.point for f in found for c in f.centres]
                                               ).reshape(-1, 3),
                     com=scene.com,
                     seconds=time.perf_counter() - t0, method=method, mode=params.mode,
                     gripper=None if params.gripper is None else params.gripper.name,
                     widened=widened, note=note)
