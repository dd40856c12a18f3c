"""Hierarchical grasp planning for parallel grippers (Section V, eq. 11-12, Algorithm 2).

A grasp centre ``g_c`` is sampled near the geometric centre of the object's point cloud. A line
through it along ``d(α, β)`` meets the mesh at its two outermost intersections ``c1`` (along
``+d``) and ``c2`` (along ``-d``), found by Embree (:mod:`tipforge.rays`). The line is feasible
when ``Ω1 ≤ |c1 - c2| ≤ Ω2`` and ``|n1 + n2| ≤ ε`` (eq. 11). For each feasible line the shared
pointing direction ``t`` sweeps the rotation about the grasp axis; both contact areas are
extracted (eq. 1-2) and the cost is ``min(γ(τa, C1) + γ(τb, C2), γ(τa, C2) + γ(τb, C1))``
(the finger swap). Levels 1..L shrink the ranges by κ around the best so far. Several centres
may be sampled; the best grasp over all of them is returned.

Decisions where the paper is silent (documented defaults in :class:`PlannerParams`):

- ``d(α, β) = (cos β cos α, cos β sin α, sin β)`` in the search frame (default: world axes at
  the cloud's centroid); ``t = 0`` is ``∂d/∂β``, positive ``t`` turns it towards ``d × ∂d/∂β``.
- The contact normal is the mean of the sampled surface normals within ``normal_radius`` of the
  hit (each oriented to the ray's side), not the hit face's normal: on an edge the face normal
  is one face's, and on a scan it is noisy, while the pad sees the surface around the contact.
- Levels after the first keep the previous best when they find nothing better; a plan with no
  feasible candidate anywhere is ``feasible=False`` with the counts, not an exception.

``method="reference"`` is Algorithm 2 as written: loops over α, β and t calling
:func:`tipforge.contact.extract_area` and :func:`tipforge.contact.difference` per candidate. The
default ``method="fast"`` batches a level's rays, gathers each contact's neighbourhood once and
transforms it into every ``t``'s frame at once, and queries each fingertip's prebuilt KD-tree
for all candidates of a level in one call; it returns the same best grasp and cost.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from tipforge import bezier
from tipforge.checks import FloatArray, check_points
from tipforge.contact import DifferenceTarget, TipShape, difference, extract_area
from tipforge.defaults import MIN_AREA_POINTS, SAMPLING_DENSITY
from tipforge.errors import ContactAreaError, GeometryError, TipforgeError
from tipforge.fingertip import DEFAULT_RESOLUTION, Design
from tipforge.frames import contact_frames
from tipforge.rays import RayScene
from tipforge.sampling import PointCloud, check_mesh, sample_surface


class PlannerError(TipforgeError):
    """Bad input to the planner."""


@dataclass(frozen=True)
class PlannerParams:
    """Parameters of Algorithm 2; the paper gives no numbers, so each default says why.

    iterations
        ``iter``: samples per range per level. 16 gives 11.25° steps on level 1 over α and β
        (a 20 mm pad on a 5 cm object spans ~20°) and 22.5° steps in t.
    kappa
        Range reduction per level (``κ ∈ N``): 2 halves the ranges, so level l's range still
        covers two of level l-1's steps around the best.
    levels
        ``L``: 3 levels reach 2.8° steps in α, β, finer than a pad's tolerance to misplacement.
    omega1, omega2
        Gripper opening range (eq. 11): 5 mm (the closed fingers' pads must not touch) to 100 mm
        (the 0-10 cm opening of Baxter's electric parallel gripper).
    epsilon
        Antipodal tolerance (eq. 11) on ``|n1 + n2|``: 0.25 allows the normals to deviate by up
        to ~14° from opposition (``2 sin(θ/2) = ε``), inside a friction cone of μ ≈ 0.25.
    centres, centre_radius
        Grasp centres sampled uniformly in a ball of 5 mm around the cloud's centroid ("a small
        range around the geometric center"); one centre per plan, as in the paper.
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
    """

    iterations: int = 16
    kappa: float = 2.0
    levels: int = 3
    omega1: float = 0.005
    omega2: float = 0.100
    epsilon: float = 0.25
    centres: int = 1
    centre_radius: float = 0.005
    density: float = SAMPLING_DENSITY
    normal_radius: float = 0.003
    resolution: tuple[int, int] = DEFAULT_RESOLUTION
    top_k: int = 5
    distinct_distance: float = 0.010
    min_points: int = MIN_AREA_POINTS

    def __post_init__(self) -> None:
        if int(self.iterations) != self.iterations or self.iterations < 2:
            raise PlannerError(f"Expected iterations (iter) ≥ 2, got {self.iterations!r}")
        if not self.kappa >= 1:
            raise PlannerError(f"Expected kappa (κ) ≥ 1, got {self.kappa!r}")
        if int(self.levels) != self.levels or self.levels < 1:
            raise PlannerError(f"Expected levels (L) ≥ 1, got {self.levels!r}")
        if not 0 <= self.omega1 <= self.omega2:
            raise PlannerError(f"Expected 0 ≤ omega1 (Ω1) ≤ omega2 (Ω2), got Ω1 = "
                               f"{self.omega1!r}, Ω2 = {self.omega2!r}")
        if not self.epsilon >= 0:
            raise PlannerError(f"Expected epsilon (ε) ≥ 0, got {self.epsilon!r}")
        if int(self.centres) != self.centres or self.centres < 1:
            raise PlannerError(f"Expected at least one grasp centre, got {self.centres!r}")
        for name in ("centre_radius", "normal_radius", "distinct_distance"):
            if not getattr(self, name) >= 0:
                raise PlannerError(f"Expected {name} ≥ 0, got {getattr(self, name)!r}")
        if not self.density > 0:
            raise PlannerError(f"Expected density > 0, got {self.density!r}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Grasp:
    """One candidate grasp: contacts, normals, pointing, cost and which tip is where."""

    cost: float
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


@dataclass(frozen=True)
class GraspPlan:
    """The planner's answer for one object and fingertip pair.

    ``best`` is the grasp of eq. 12 (None when ``feasible`` is False); ``swapped`` means tip a
    is on c2 and tip b on c1. ``gamma_a``/``gamma_b`` are each tip's γ at its contact. ``levels``
    holds per level the lines cast, lines feasible by eq. 11, candidates evaluated (feasible
    lines × t) and candidates with enough points; ``searched`` the contacts of each level's
    feasible lines (for a Fig 5-style picture); ``top`` the best distinct grasps among the
    candidates evaluated in full (the fast method skips candidates that provably cannot beat
    the best, so beyond ``best`` its ``top`` may list fewer or other runners-up than the
    reference's).
    """

    feasible: bool
    best: Grasp | None
    top: tuple[Grasp, ...]
    levels: tuple[dict[str, int], ...]
    searched: tuple[FloatArray, ...]
    centres: FloatArray
    seconds: float
    method: str

    def __getattr__(self, name: str) -> Any:
        # plan.cost, plan.c1, ... read through to the best grasp
        if name in Grasp.__dataclass_fields__:
            best = self.__dict__.get("best")
            if best is None:
                return float("inf") if name == "cost" else None
            return getattr(best, name)
        raise AttributeError(name)


@dataclass
class _Object:
    cloud: PointCloud
    tree: cKDTree
    scene: RayScene
    tip: TipShape
    tips: tuple[DifferenceTarget, DifferenceTarget]
    params: PlannerParams
    frame: FloatArray
    candidates: list[Grasp] = field(default_factory=list)


def _check_design(design: Design, name: str) -> Design:
    if not isinstance(design, Design):
        raise PlannerError(f"Expected {name} to be a fingertip Design, got {type(design).__name__}")
    bezier.check_control(design.control)
    return design


def _prepare(mesh: trimesh.Trimesh, tip_a: Design, tip_b: Design, params: PlannerParams,
             rng: np.random.Generator, frame: ArrayLike | None) -> _Object:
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
    # leafsize 32: measured 1.4x faster than the default 16 for points off the surface
    tips = tuple(DifferenceTarget(p, leafsize=32) for p in (
        bezier.discretise(d.control, params.resolution) for d in (a, b)))
    return _Object(cloud=cloud, tree=cKDTree(cloud.points), scene=RayScene(mesh), tip=a.tip,
                   tips=(tips[0], tips[1]), params=params, frame=r)


def _directions(frame: FloatArray, alpha: FloatArray, beta: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit d(α, β), its ∂/∂β direction e, and f = d × e, in world coordinates."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    d = np.stack([cb * ca, cb * sa, sb], axis=-1) @ frame.T
    e = np.stack([-sb * ca, -sb * sa, cb], axis=-1) @ frame.T
    return d, e, np.cross(d, e)


def _contact_normals(obj: _Object, points: FloatArray, face_normals: FloatArray) -> FloatArray:
    """Mean of the sampled normals within ``normal_radius`` of each hit, each neighbour's normal
    oriented to the hit's (ray-oriented) face normal; the face normal where none is near."""
    out = face_normals.copy()
    if obj.params.normal_radius <= 0 or len(points) == 0:
        return out
    nb = obj.tree.query_ball_point(points, obj.params.normal_radius)
    normals = obj.cloud.normals
    for k, idx in enumerate(nb):
        if len(idx):
            m = normals[idx]
            m = np.where((m @ face_normals[k])[:, None] < 0, -m, m)
            s = m.sum(axis=0)
            norm = np.linalg.norm(s)
            if norm > 0:
                out[k] = s / norm
    return out


def _lines(obj: _Object, centre: FloatArray, alphas: FloatArray, betas: FloatArray) -> dict:
    grid_a, grid_b = np.meshgrid(alphas, betas, indexing="ij")
    aa, bb = grid_a.reshape(-1), grid_b.reshape(-1)
    d, e, f = _directions(obj.frame, aa, bb)
    hits = obj.scene.outermost(np.repeat(centre[None, :], len(d), axis=0), d)
    p = obj.params
    ok = hits.hit.copy()
    k = np.flatnonzero(ok)
    n1 = np.full_like(hits.n1, np.nan)
    n2 = np.full_like(hits.n2, np.nan)
    n1[k] = _contact_normals(obj, hits.c1[k], hits.n1[k])
    n2[k] = _contact_normals(obj, hits.c2[k], hits.n2[k])
    with np.errstate(invalid="ignore"):
        width = np.linalg.norm(hits.c1 - hits.c2, axis=1)
        anti = np.linalg.norm(n1 + n2, axis=1)
        ok &= (width >= p.omega1) & (width <= p.omega2) & (anti <= p.epsilon)
    return {"alpha": aa, "beta": bb, "e": e, "f": f, "c1": hits.c1, "c2": hits.c2, "n1": n1,
            "n2": n2, "feasible": ok}


def _pointings(e: FloatArray, f: FloatArray, ts: FloatArray) -> FloatArray:
    return np.cos(ts)[:, None] * e[None, :] + np.sin(ts)[:, None] * f[None, :]


def _grasp(obj: _Object, lines: dict, k: int | np.integer, t: float, pointing: FloatArray,
           cost1: float, cost2: float, parts: tuple[float, float, float, float],
           centre: FloatArray) -> Grasp:
    swapped = cost2 < cost1
    ga1, gb2, ga2, gb1 = parts
    return Grasp(cost=min(cost1, cost2), alpha=float(lines["alpha"][k]),
                 beta=float(lines["beta"][k]), t=float(t), c1=lines["c1"][k].copy(),
                 c2=lines["c2"][k].copy(), n1=lines["n1"][k].copy(), n2=lines["n2"][k].copy(),
                 pointing=pointing.copy(), swapped=bool(swapped),
                 gamma_a=ga2 if swapped else ga1, gamma_b=gb1 if swapped else gb2,
                 centre=centre.copy())


def _level_reference(obj: _Object, centre: FloatArray, lines: dict, ts: FloatArray,
                     counts: dict[str, int], bound: float) -> list[Grasp]:
    """Algorithm 2's inner loops as written: extract_area and difference per candidate."""
    out = []
    p, pts, nrm = obj.params, obj.cloud.points, obj.cloud.normals
    ta, tb = obj.tips[0].points, obj.tips[1].points
    for k in np.flatnonzero(lines["feasible"]):
        for t in map(float, ts):
            counts["evaluated"] += 1
            pointing = _pointings(lines["e"][k], lines["f"][k], np.array([t]))[0]
            try:
                a1 = extract_area(pts, nrm, lines["c1"][k], lines["n1"][k], pointing, obj.tip,
                                  min_points=p.min_points)
                a2 = extract_area(pts, nrm, lines["c2"][k], lines["n2"][k], pointing, obj.tip,
                                  min_points=p.min_points)
            except ContactAreaError:
                continue
            except GeometryError:  # pointing parallel to a contact normal
                continue
            counts["scored"] += 1
            ga1, gb2 = difference(ta, a1), difference(tb, a2)
            ga2, gb1 = difference(ta, a2), difference(tb, a1)
            out.append(_grasp(obj, lines, k, t, pointing, ga1 + gb2, ga2 + gb1,
                              (ga1, gb2, ga2, gb1), centre))
    return out


#: Candidate areas are scored in BOUND_STRIDE interleaved point subsets; after each subset, the
#: partial sums bound γ from below and candidates that cannot beat the best are dropped before
#: the rest of their points are queried. The FIRST_BATCH most promising candidates are
#: evaluated in full first so that there is a best to beat.
BOUND_STRIDE = 8
FIRST_BATCH = 32


def _level_fast(obj: _Object, centre: FloatArray, lines: dict, ts: FloatArray,
                counts: dict[str, int], bound: float) -> list[Grasp]:
    """The same candidates as :func:`_level_reference`, batched, and pruned exactly: a candidate
    whose lower bound (from a subset of its points) exceeds the best cost known is skipped, as
    it can neither be the level's best nor beat ``bound``. Returns the candidates evaluated in
    full, in Algorithm 2's (α, β, t) order."""
    p = obj.params
    feasible = np.flatnonzero(lines["feasible"])
    if len(feasible) == 0:
        return []
    half = obj.tip.half_extents
    reach = float(np.linalg.norm(half))
    pts, nrm = obj.cloud.points, obj.cloud.normals
    cand: list[tuple[int, int, FloatArray]] = []
    areas1: list[FloatArray] = []
    areas2: list[FloatArray] = []
    hoods = {side: [np.asarray(sorted(i), dtype=np.int64) for i in obj.tree.query_ball_point(
        lines["c" + side][feasible], reach)] for side in ("1", "2")}
    for j, k in enumerate(feasible):
        pointing = _pointings(lines["e"][k], lines["f"][k], ts)
        per_side: list[list[FloatArray] | None] = []
        for side in ("1", "2"):
            c, n = lines["c" + side][k], lines["n" + side][k]
            nb = hoods[side][j]
            try:
                frames = contact_frames(np.repeat(n[None, :], len(ts), axis=0), pointing)
            except GeometryError:
                per_side.append(None)
                continue
            nb = nb[(nrm[nb] @ frames[0][:, 2]) < 0.0]  # facing filter: Z^F is the same for all t
            local = (pts[nb] - c)[None, :, :] @ frames
            inside = np.all(np.abs(local) <= half, axis=2)
            per_side.append([local[q][inside[q]] for q in range(len(ts))])
        for q in range(len(ts)):
            counts["evaluated"] += 1
            s1, s2 = per_side
            if s1 is None or s2 is None:
                continue
            if len(s1[q]) < p.min_points or len(s2[q]) < p.min_points:
                continue
            counts["scored"] += 1
            cand.append((int(k), q, pointing[q]))
            areas1.append(s1[q])
            areas2.append(s2[q])
    if not cand:
        return []
    n1 = np.array([len(a) for a in areas1], dtype=np.float64)
    n2 = np.array([len(a) for a in areas2], dtype=np.float64)
    same = np.array_equal(obj.tips[0].points, obj.tips[1].points)
    # Partial sums of eq. 3's squared z-differences per (tip, area) over the point subsets
    # offset::BOUND_STRIDE seen so far; every term is ≥ 0, so sum/n bounds γ from below.
    sums = {key: np.zeros(len(cand)) for key in ("a1", "a2", "b1", "b2")}
    areas = {"1": areas1, "2": areas2}
    tips = {"a": obj.tips[0], "b": obj.tips[1]}

    def add_chunk(idx: np.ndarray, offset: int) -> None:
        for key in ("a1", "a2") if same else ("a1", "a2", "b1", "b2"):
            sub = [areas[key[1]][i] for i in idx]
            sums[key][idx] += tips[key[0]].partial_sums(sub, BOUND_STRIDE, offset)
        if same:
            sums["b1"][idx], sums["b2"][idx] = sums["a1"][idx], sums["a2"][idx]

    def lower(idx: np.ndarray) -> FloatArray:
        return np.minimum(sums["a1"][idx] / n1[idx] + sums["b2"][idx] / n2[idx],
                          sums["a2"][idx] / n2[idx] + sums["b1"][idx] / n1[idx]
                          ) * (1.0 - 1e-12)  # rounding slack

    best = float(bound)
    done: list[tuple[int, Grasp]] = []
    evaluated = np.zeros(len(cand), dtype=bool)

    def evaluate(idx: np.ndarray) -> None:
        nonlocal best
        a1 = [areas1[i] for i in idx]
        a2 = [areas2[i] for i in idx]
        ga1, ga2 = obj.tips[0].gammas(a1), obj.tips[0].gammas(a2)
        gb1 = ga1 if same else obj.tips[1].gammas(a1)
        gb2 = ga2 if same else obj.tips[1].gammas(a2)
        for j, i in enumerate(idx):
            k, q, pointing = cand[i]
            g = _grasp(obj, lines, k, float(ts[q]), pointing, ga1[j] + gb2[j], ga2[j] + gb1[j],
                       (ga1[j], gb2[j], ga2[j], gb1[j]), centre)
            done.append((int(i), g))
            best = min(best, g.cost)
        evaluated[idx] = True

    everyone = np.arange(len(cand))
    add_chunk(everyone, 0)
    # the most promising candidates in full first, so the bound has something to beat
    first = np.argsort(lower(everyone), kind="stable")[:FIRST_BATCH]
    evaluate(first[lower(first) <= best])
    for offset in range(1, BOUND_STRIDE):
        alive = everyone[~evaluated]
        alive = alive[lower(alive) <= best]
        if len(alive) == 0:
            break
        add_chunk(alive, offset)
    alive = everyone[~evaluated]
    alive = alive[np.argsort(lower(alive), kind="stable")]
    start, batch = 0, FIRST_BATCH
    while start < len(alive):
        chunk = alive[start:start + batch]
        chunk = chunk[lower(chunk) <= best]  # full γ only where the bound still allows it
        start += batch
        batch *= 2
        if len(chunk):
            evaluate(chunk)
    counts["pruned"] = counts.get("pruned", 0) + len(cand) - len(done)
    return [g for _, g in sorted(done, key=lambda x: x[0])]


def _sample_centres(cloud: PointCloud, params: PlannerParams, frame: FloatArray,
                    rng: np.random.Generator) -> FloatArray:
    """Centres uniform in a ball of ``centre_radius`` around the cloud's centroid; the offsets
    are drawn in the search frame, so a rigid motion of the scene moves them rigidly."""
    direction = rng.normal(size=(params.centres, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    radius = params.centre_radius * rng.random(params.centres) ** (1 / 3)
    return cloud.points.mean(axis=0) + (direction * radius[:, None]) @ frame.T


def _distinct(candidates: list[Grasp], k: int, distance: float) -> tuple[Grasp, ...]:
    out: list[Grasp] = []
    for g in sorted(candidates, key=lambda g: g.cost):
        if len(out) >= k:
            break
        close = False
        for h in out:
            same = max(np.linalg.norm(g.c1 - h.c1), np.linalg.norm(g.c2 - h.c2))
            flipped = max(np.linalg.norm(g.c1 - h.c2), np.linalg.norm(g.c2 - h.c1))
            if min(same, flipped) < distance:
                close = True
                break
        if not close:
            out.append(g)
    return tuple(out)


def plan(
    mesh: trimesh.Trimesh,
    tip_a: Design,
    tip_b: Design,
    params: PlannerParams | None = None,
    rng: np.random.Generator | int | None = None,
    method: str = "fast",
    centres: ArrayLike | None = None,
    search_frame: ArrayLike | None = None,
) -> GraspPlan:
    """Plan the grasp whose contact areas best match the two fingertips (Algorithm 2).

    Parameters
    ----------
    mesh : the object (metres); need not be watertight.
    tip_a, tip_b : fingertip designs with the same pad box.
    params : :class:`PlannerParams` (defaults documented there).
    rng : seed of the object's surface sampling and of the grasp centres.
    method : ``"fast"`` (default) or ``"reference"`` (Algorithm 2 written out).
    centres : (k, 3) float grasp centres to use instead of sampling them.
    search_frame : (3, 3) rotation whose axes the spherical angles refer to (default: world).

    Returns
    -------
    GraspPlan
    """
    t0 = time.perf_counter()
    params = params or PlannerParams()
    if not isinstance(params, PlannerParams):
        raise PlannerError(f"Expected params to be PlannerParams, got {type(params).__name__}")
    if method not in ("fast", "reference"):
        raise PlannerError(f"Expected method 'fast' or 'reference', got {method!r}")
    gen = np.random.default_rng(rng)
    obj = _prepare(mesh, tip_a, tip_b, params, gen, search_frame)
    gcs = (check_points(centres, "grasp centres", allow_empty=False) if centres is not None
           else _sample_centres(obj.cloud, params, obj.frame, gen))
    level_fn = _level_fast if method == "fast" else _level_reference
    it, kappa = int(params.iterations), float(params.kappa)
    counts = [{"lines": 0, "feasible_lines": 0, "evaluated": 0, "scored": 0, "pruned": 0}
              for _ in range(params.levels)]
    searched: list[list[FloatArray]] = [[] for _ in range(params.levels)]
    best: Grasp | None = None
    everything: list[Grasp] = []
    for centre in gcs:
        a_star = b_star = t_star = 0.0
        best_here: Grasp | None = None
        for level in range(params.levels):
            shrink = kappa ** level
            alphas = np.linspace(a_star - np.pi / (2 * shrink), a_star + np.pi / (2 * shrink), it)
            betas = np.linspace(b_star - np.pi / (2 * shrink), b_star + np.pi / (2 * shrink), it)
            ts = np.linspace(t_star - np.pi / shrink, t_star + np.pi / shrink, it)
            lines = _lines(obj, centre, alphas, betas)
            c = counts[level]
            c["lines"] += len(lines["alpha"])
            c["feasible_lines"] += int(lines["feasible"].sum())
            f = lines["feasible"]
            searched[level].append(np.concatenate([lines["c1"][f], lines["c2"][f]]))
            found = level_fn(obj, centre, lines, ts, c,
                             np.inf if best_here is None else best_here.cost)
            everything.extend(found)
            for g in found:  # strict improvement, in (α, β, t) order: Algorithm 2 line 18
                if best_here is None or g.cost < best_here.cost:
                    best_here = g
            if best_here is not None:
                a_star, b_star, t_star = best_here.alpha, best_here.beta, best_here.t
        if best_here is not None and (best is None or best_here.cost < best.cost):
            best = best_here
    return GraspPlan(feasible=best is not None, best=best,
                     top=_distinct(everything, params.top_k, params.distinct_distance),
                     levels=tuple(counts),
                     searched=tuple(np.concatenate(s) if s else np.zeros((0, 3))
                                    for s in searched),
                     centres=gcs, seconds=time.perf_counter() - t0, method=method)
