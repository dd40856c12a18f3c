"""Fingertip design (eq. 9-10): one Bézier surface per contact primitive, optimised by SQP.

The fingertip surface ``τ(ρ)`` is a degree (3, 3) Bézier surface over the pad's footprint
``w × l`` in the contact frame. Its control points keep the regular x-y grid of
:func:`tipforge.bezier.regular_control` and only their heights z are optimised:

- eq. 8 fixes the corners' x and y; those coordinates are removed from the variables (the
  equivalent of the paper's equality constraints), and so are the other control points' x and y:
  the surface stays a height field over the footprint, which a printer can build and which never
  folds. With the correspondence of eq. 3 held fixed the objective does not depend on x and y at
  all, so an SQP step would never move them anyway.

γ against a surface is eq. 3 with the fingertip's discretisation as the other set: the surface
is evaluated on a regular (u, v) grid of ``resolution`` points (default 64 × 64 = 4096 points,
ten times a default contact area's ~400, spaced 0.32 mm against the areas' ~1 mm), so the
contact area is always the smaller set, the source, and the measure does not flip with
resolution. Each area point is paired with its nearest grid point in 3-D. Like eq. 3 between two
sampled areas, the value carries the sampling of both sets: a surface through an area's points
still has γ ≈ (slope × spacing)² / 12 where the grid points miss them (about (0.1 mm)² at slope
1); the planner uses the same measure, so design and planning residuals (Fig 7, Fig 11) compare.

The objective (eq. 10) is ``Σ_i γ(τ(ρ), C_i)``. With the nearest-neighbour assignment held
fixed each residual is linear in the control heights, so the gradient is exact wherever the
assignment does not change (almost everywhere). ``scipy.optimize.minimize(method="SLSQP")``
minimises it, in millimetres so that SLSQP's tolerances apply to a well-scaled objective, from
four starts (the bounded least-squares fit of z at the areas' (x, y), a convex problem; the same
fit with a smoothness term; the flat surface; the mean of the member areas' own fits) and then
``BASIN_HOPS`` seeded basin hops from the best so far (eq. 10 against a discretised surface has
many local optima), the best kept: the design is never worse than the fit. From each start, two
stages:

1. SLSQP on eq. 10 itself, the assignment recomputed at every evaluation, until an iteration
   gains less than ``STAGE1_RTOL`` of the start's objective (past that the line searches fail on
   the assignment's kinks);
2. assign-and-solve rounds: fix the assignment, solve the then quadratic eq. 10 by SLSQP (in
   diagonally scaled heights), reassign, until reassigning no longer lowers eq. 10. That fixed
   point is the convergence certificate; a design without one is reported as not converged.

Each evaluation makes one nearest-neighbour pass, and its assignment is reused by stage 2.

Parts of the footprint no area covers: eq. 10 does not see the control heights there (no area
point is near the surface they shape), so they keep the values of the start, and a height that
few points see can run to a bound at no cost. The smooth least-squares fit (``SMOOTHING``) gives
them the smooth continuation of the covered surface, and a height that ends at a bound though
eq. 10 does not hold it there is moved back to that continuation: no spike is printed that no
area asked for.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from tipforge import bezier, defaults
from tipforge.checks import FloatArray, check_points
from tipforge.contact import ContactArea, TipShape
from tipforge.defaults import MIN_AREA_POINTS
from tipforge.errors import TipforgeError

#: Discretisation of the fingertip surface (points per side): 64² = 4096 points, ten times a
#: default contact area, spaced 0.32 mm on a 20 mm pad (the areas are sampled ~1 mm apart).
DEFAULT_RESOLUTION = (64, 64)
#: SLSQP budget and tolerance. ``ftol`` is SLSQP's absolute goal on the objective, here in mm²:
#: 1e-10 mm² is an RMS height change of 10 nm, far below printing tolerance (~0.1 mm).
DEFAULT_MAX_ITER = 200
DEFAULT_FTOL = 1e-10
#: Contact-area points may lie at most this fraction of the box's size outside it (rounding of
#: frame transforms); farther out, the points are not in a contact frame.
BOX_SLACK = 1e-6
#: Rounds of assign-and-solve: fix the nearest-neighbour assignment, solve the then quadratic
#: eq. 10 by SLSQP, reassign. Each round must lower eq. 10 by this fraction or the search stops
#: at the fixed point (measured: the training primitives settle in 3-12 rounds).
MAX_ROUNDS = 50
FIXED_POINT_RTOL = 1e-9
#: Stage 1 (SLSQP on eq. 10 with the assignment recomputed at every evaluation) stops when an
#: iteration gains less than this fraction of the start's objective; stage 2 takes over.
#: Measured on the training primitives and a synthetic one (bench/fingertip.py): 1e-5 keeps the
#: final objective within 0.1% of running stage 1 to SLSQP's own ftol, at a fifth of the time.
STAGE1_RTOL = 1e-5
#: Smallest variable scale, relative to the largest (a control point no area point sees would
#: otherwise get scale 0).
SCALE_FLOOR = 1e-6
#: Internal length unit of the optimisation: millimetres.
MM = 1e3


class FingertipError(TipforgeError):
    """Bad input to fingertip design, or a design that did not converge."""


@dataclass(frozen=True)
class Design:
    """A fingertip design: a Bézier surface over the pad's footprint.

    Attributes
    ----------
    control : (m+1, n+1, 3) float
        Control points in the contact frame, metres.
    tip : TipShape
    residuals : (k,) float
        γ of the surface against each input area, in input order (m²).
    objective : float
        Their sum (eq. 10), m².
    converged : bool
    status : str
        The optimiser's message.
    iterations : int
    evaluations : int
        Objective evaluations (each one nearest-neighbour pass over every area point).
    seconds : float
    initial_objective : float
        Eq. 10 at the bounded least-squares fit, the first start.
    lsq_objective : float
        Eq. 10 of the bounded least-squares fit (the design never exceeds it).
    start_objectives, start_names : eq. 10 reached from each start and each basin hop of the
        design, and their names: the spread says how much the local optima differ.
    """

    control: FloatArray
    tip: TipShape
    residuals: FloatArray
    objective: float
    converged: bool = True
    status: str = ""
    iterations: int = 0
    evaluations: int = 0
    seconds: float = 0.0
    initial_objective: float = float("nan")
    gradient: str = "analytic"
    lsq_objective: float = float("nan")
    start_objectives: tuple[float, ...] = ()
    start_names: tuple[str, ...] = ()

    @property
    def rms_mm(self) -> FloatArray:
        """RMS height error √γ per area, millimetres (what a person reads)."""
        return np.sqrt(self.residuals) * MM


def _area_points(area: ContactArea | ArrayLike, k: int, tip: TipShape) -> FloatArray:
    pts = area.points if isinstance(area, ContactArea) else area
    p = check_points(pts, f"contact area {k}")
    if len(p) < MIN_AREA_POINTS:
        raise FingertipError(f"contact area {k} holds {len(p)} points, fewer than the minimum "
                             f"{MIN_AREA_POINTS} (twice the control points of the surface)")
    limit = tip.half_extents * (1.0 + BOX_SLACK)
    outside = np.any(np.abs(p) > limit, axis=1)
    if np.any(outside):
        q = p[int(np.flatnonzero(outside)[0])]
        raise FingertipError(
            f"contact area {k} is not in a contact frame of the {tip.width * MM:g} × "
            f"{tip.length * MM:g} × {tip.depth * MM:g} mm box: {int(outside.sum())} points "
            f"outside it, e.g. {np.round(q * MM, 3).tolist()} mm")
    return p


class _Surface:
    """A height-field Bézier surface over the footprint, in millimetres, discretised."""

    def __init__(self, tip: TipShape, degree: tuple[int, int],
                 resolution: tuple[int, int]) -> None:
        self.degree = degree
        self.w, self.l = tip.width * MM, tip.length * MM
        u, v = bezier.grid_parameters(resolution)
        self.grid_basis = bezier.basis(degree, u, v)
        self.grid_xy = np.column_stack([-self.w / 2 + self.w * v, -self.l / 2 + self.l * u])

    def points(self, z: FloatArray) -> FloatArray:
        """The discretised surface τ(ρ): (R·R, 3) points, mm."""
        return np.column_stack([self.grid_xy, self.grid_basis @ z])

    def residuals(self, z: FloatArray, areas: Sequence[FloatArray], want_grad: bool
                  ) -> tuple[FloatArray, FloatArray | None]:
        """γ per area (mm², eq. 3 with the area as source) and, if asked, the gradient of their
        sum with respect to z: with the nearest-neighbour assignment fixed, each residual is
        linear in z, so the gradient is exact wherever the assignment does not change."""
        gam, grad, _ = self.evaluate(z, _Areas.stack(areas), want_grad)
        return gam, grad

    def evaluate(self, z: FloatArray, areas: _Areas, want_grad: bool
                 ) -> tuple[FloatArray, FloatArray | None, np.ndarray]:
        """``residuals`` plus the nearest grid point of every area point (the assignment)."""
        _, idx = cKDTree(self.points(z)).query(areas.points)
        b = self.grid_basis[idx]
        r = areas.points[:, 2] - b @ z
        gam = np.bincount(areas.owner, weights=r * r, minlength=areas.count) / areas.sizes
        if not want_grad:
            return gam, None, idx
        return gam, -2.0 * ((r * areas.weight) @ b), idx


@dataclass(frozen=True)
class _Areas:
    """The areas of a primitive stacked: points (mm), the owner of each point and eq. 10's
    per-point weight 1/|C_i|."""

    points: FloatArray
    owner: np.ndarray
    sizes: np.ndarray
    weight: FloatArray
    count: int

    @classmethod
    def stack(cls, areas: Sequence[FloatArray]) -> _Areas:
        sizes = np.array([len(a) for a in areas])
        owner = np.repeat(np.arange(len(areas)), sizes)
        return cls(points=np.concatenate(areas), owner=owner, sizes=sizes,
                   weight=1.0 / sizes[owner], count=len(areas))


#: Weight of the smoothness term of the smooth least-squares fit (a start, and the continuation
#: that uncovered control heights return to): the sum of squared second differences of the
#: control heights (mm²) next to the fit's mean squared residuals (mm²). A control height that
#: few points of the areas see, or none, follows the smooth continuation of the surface instead
#: of running to a bound. It is a trade, not a tie-break: on a fully covered random height field
#: it moves control heights by millimetres, which is why the baseline below uses LSQ_TIE_BREAK.
SMOOTHING = 1e-4
#: Smoothness weight of the least-squares baseline: only a tie-break for control heights no
#: area point sees at all (their basis columns are zero); it moves the fit of a fully covered
#: surface by ~1e-7 mm (tests/test_fingertip.py), so the baseline is the best bounded z-only
#: least-squares fit.
LSQ_TIE_BREAK = 1e-12
#: Basin hops after the starts (``defaults.BASIN_HOPS``, why there).
BASIN_HOPS = defaults.BASIN_HOPS
HOP_SUBSET = (2, 5)
HOP_SIGMA = 0.25
#: A control height this close to a bound (mm) is "at" it.
AT_BOUND_MM = 1e-6
#: Eq. 10 a design may give up (relative) to move control heights off a bound that the areas
#: barely hold, back to the smooth continuation: 0.1 %, a hundredth of the spread between
#: starts measured on the training primitives, for a surface without printed spikes.
SPIKE_RTOL = 1e-3


def _second_differences(degree: tuple[int, int]) -> FloatArray:
    """Rows of the second differences of a (m+1) × (n+1) grid of control heights, along u and
    along v: the smoothness term is the sum of their squares."""
    m, n = degree[0] + 1, degree[1] + 1
    rows = []
    for i in range(m):
        for j in range(n):
            for di, dj in ((1, 0), (0, 1)):
                if 0 < i < m - 1 or di == 0:
                    if di == 1:
                        row = np.zeros(m * n)
                        row[(i - 1) * n + j], row[i * n + j], row[(i + 1) * n + j] = 1, -2, 1
                        rows.append(row)
                if 0 < j < n - 1 and dj == 1:
                    row = np.zeros(m * n)
                    row[i * n + j - 1], row[i * n + j], row[i * n + j + 1] = 1, -2, 1
                    rows.append(row)
    return np.array(rows) if rows else np.zeros((0, m * n))  # degree 1: nothing to bend


def bounded_fit(surface: _Surface, areas: Sequence[FloatArray], lo: float, hi: float,
                smoothing: float = SMOOTHING) -> FloatArray:
    """The bounded least-squares fit (a convex problem, ``scipy.optimize.lsq_linear``): control
    heights z in [lo, hi] minimising Σ_i mean (p_z - z(p_x, p_y))² (each area weighted by
    1/|C_i| as in eq. 10, the surface point straight above each area point) plus ``smoothing``
    times the squared second differences of z."""
    from scipy.optimize import lsq_linear

    rows, rhs = [], []
    for a in areas:
        u = np.clip((a[:, 1] + surface.l / 2) / surface.l, 0, 1)
        v = np.clip((a[:, 0] + surface.w / 2) / surface.w, 0, 1)
        scale = 1.0 / np.sqrt(len(a))
        rows.append(bezier.basis(surface.degree, u, v) * scale)
        rhs.append(a[:, 2] * scale)
    if smoothing > 0:
        rows.append(np.sqrt(smoothing) * _second_differences(surface.degree))
        rhs.append(np.zeros(len(rows[-1])))
    fit = lsq_linear(np.concatenate(rows), np.concatenate(rhs), bounds=(lo, hi), method="bvls")
    return np.clip(np.asarray(fit.x, dtype=np.float64), lo, hi)


def _control_from_z(tip: TipShape, degree: tuple[int, int], z_mm: FloatArray) -> FloatArray:
    c = bezier.regular_control(tip.width, tip.length, degree)
    c[:, :, 2] = z_mm.reshape(degree[0] + 1, degree[1] + 1) / MM
    return c


def residuals(control: ArrayLike, areas: Sequence[ContactArea | ArrayLike], tip: TipShape,
              resolution: tuple[int, int] = DEFAULT_RESOLUTION) -> FloatArray:
    """γ (m²) of a height-field surface (regular x-y control grid) against each area."""
    c = bezier.check_control(control)
    reg = bezier.regular_control(tip.width, tip.length, (c.shape[0] - 1, c.shape[1] - 1))
    if not np.allclose(c[:, :, :2], reg[:, :, :2], rtol=0, atol=1e-12):
        raise FingertipError("Expected control points on the regular x-y grid of the footprint")
    degree = (c.shape[0] - 1, c.shape[1] - 1)
    pts = [_area_points(a, k, tip) * MM for k, a in enumerate(areas)]
    _check_resolution(pts, resolution)
    surface = _Surface(tip, degree, resolution)
    gam, _ = surface.residuals(c[:, :, 2].reshape(-1) * MM, pts, want_grad=False)
    return gam / (MM * MM)


def _check_resolution(pts: Sequence[FloatArray], resolution: tuple[int, int]) -> None:
    n_surface = int(resolution[0]) * int(resolution[1])
    biggest = max(len(p) for p in pts)
    if biggest >= n_surface:
        raise FingertipError(
            f"the surface discretisation ({resolution[0]} × {resolution[1]} = {n_surface} "
            f"points) must be denser than every contact area (largest: {biggest} points) so "
            f"that the area is γ's source set; raise the resolution")


@dataclass(frozen=True)
class _Problem:
    """One primitive's design problem: the surface, its areas (mm), the height bounds and the
    optimiser's settings."""

    surface: _Surface
    areas: _Areas
    lo: float
    hi: float
    gradient: str
    max_iter: int
    ftol: float

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(self.lo, self.hi)] * self.surface.grid_basis.shape[1]


@dataclass(frozen=True)
class _Eval:
    """Eq. 10 at z (mm²) with γ per area and the nearest-neighbour assignment it used."""

    z: FloatArray
    value: float
    gam: FloatArray
    idx: np.ndarray


class _Objective:
    """Eq. 10 for SLSQP, counting its evaluations and keeping the last one (stage 2 starts from
    the assignment stage 1 ended with: one nearest-neighbour pass per point z)."""

    def __init__(self, problem: _Problem) -> None:
        self.problem, self.count = problem, 0
        self.last: _Eval | None = None

    def at(self, z: FloatArray, want_grad: bool = False) -> tuple[_Eval, FloatArray | None]:
        if not want_grad and self.last is not None and np.array_equal(self.last.z, z):
            return self.last, None
        self.count += 1
        gam, grad, idx = self.problem.surface.evaluate(z, self.problem.areas, want_grad)
        self.last = _Eval(z=z.copy(), value=float(gam.sum()), gam=gam, idx=idx)
        return self.last, grad

    def value(self, z: FloatArray) -> float:
        return self.at(z)[0].value

    def value_and_grad(self, z: FloatArray) -> tuple[float, FloatArray | None]:
        e, grad = self.at(z, want_grad=True)
        return e.value, grad


@dataclass(frozen=True)
class _Solution:
    """A design from one start: its evaluation, SLSQP iterations and the fixed-point verdict."""

    best: _Eval
    iterations: int
    converged: bool
    status: str


def _stage1(obj: _Objective, start: _Eval) -> tuple[_Eval, int]:
    """SLSQP on eq. 10 itself, the nearest neighbours recomputed at every evaluation, until an
    iteration gains less than STAGE1_RTOL of the start's objective: past that it chases the
    assignment's kinks with failing line searches (measured on the training primitives: 80-90%
    of its evaluations bought the last 0.6%), which stage 2 settles exactly in a few rounds."""
    p = obj.problem
    options = {"maxiter": int(p.max_iter), "ftol": max(float(p.ftol), STAGE1_RTOL * start.value)}
    if p.gradient == "analytic":
        res = minimize(obj.value_and_grad, start.z, jac=True, method="SLSQP", bounds=p.bounds,
                       options=options)
    else:
        res = minimize(obj.value, start.z, jac=None, method="SLSQP", bounds=p.bounds,
                       options=options)
    end, _ = obj.at(np.asarray(res.x, dtype=np.float64))
    return (end if end.value < start.value else start), int(res.nit)


def _fixed_assignment_step(obj: _Objective, e: _Eval) -> tuple[FloatArray | None, int, str]:
    """With the nearest-neighbour assignment of ``e`` fixed, eq. 10 is a quadratic in z: its
    bounded minimum by SLSQP, in heights scaled by √H_jj (H its Hessian): control points that
    few area points see have tiny curvature, and SLSQP's BFGS model, which starts from the
    identity, needs many iterations to learn them (measured: 3-4x fewer iterations); a
    diagonal scaling keeps the bounds a box. Returns the minimiser (None if SLSQP failed), the
    iterations and SLSQP's message."""
    p, areas = obj.problem, obj.problem.areas
    b = p.surface.grid_basis[e.idx]
    h_diag = 2.0 * (areas.weight @ (b * b))
    scale = np.sqrt(np.maximum(h_diag, SCALE_FLOOR * h_diag.max()))

    def fixed(y: FloatArray) -> float:
        r = areas.points[:, 2] - b @ (y / scale)
        return float(np.sum(areas.weight * r * r))

    def fixed_grad(y: FloatArray) -> FloatArray:
        r = areas.points[:, 2] - b @ (y / scale)
        return np.asarray(-2.0 * ((areas.weight * r) @ b)) / scale

    res = minimize(fixed, e.z * scale, jac=fixed_grad if p.gradient == "analytic" else None,
                   method="SLSQP", bounds=list(zip(p.lo * scale, p.hi * scale, strict=True)),
                   options={"maxiter": int(p.max_iter), "ftol": float(p.ftol)})
    z = np.asarray(res.x, dtype=np.float64) / scale if res.success else None
    return z, int(res.nit), str(res.message)


def _stage2(obj: _Objective, start: _Eval) -> _Solution:
    """Assign-and-solve rounds to a fixed point, the convergence certificate: fix the
    assignment, solve the quadratic, reassign, until reassigning no longer lowers eq. 10."""
    current, iterations = start, 0
    for rounds in range(1, MAX_ROUNDS + 1):
        z, nit, message = _fixed_assignment_step(obj, current)
        iterations += nit
        if z is None:
            return _Solution(current, iterations, False,
                             f"SLSQP failed in round {rounds}: {message}")
        candidate, _ = obj.at(z)
        if candidate.value >= current.value * (1.0 - FIXED_POINT_RTOL):
            return _Solution(current, iterations, True,
                             f"converged: nearest-neighbour assignment settled after {rounds} "
                             f"round{'s' if rounds > 1 else ''} of SLSQP")
        current = candidate
    return _Solution(current, iterations, False, f"no fixed point within {MAX_ROUNDS} rounds")


def _solve(problem: _Problem, z0: FloatArray) -> tuple[_Solution, int]:
    """Eq. 10 minimised from one start (both stages); never worse than the start. Returns the
    solution and the evaluations it took."""
    obj = _Objective(problem)
    start, _ = obj.at(np.clip(z0, problem.lo, problem.hi))
    after1, nit = _stage1(obj, start)
    solution = _stage2(obj, after1)
    return _Solution(solution.best, nit + solution.iterations, solution.converged,
                     solution.status), obj.count


def _starts(problem: _Problem, areas: Sequence[FloatArray], fit: FloatArray,
            smooth: FloatArray) -> list[tuple[str, FloatArray]]:
    """The starts of a design: the bounded least-squares fit, its smooth variant, the flat
    surface and the mean of the member areas' own (smooth) fits."""
    own = np.mean([bounded_fit(problem.surface, [a], problem.lo, problem.hi) for a in areas],
                  axis=0)
    return [("least-squares", fit), ("smooth least-squares", smooth),
            ("flat", np.zeros_like(fit)), ("mean of own fits", own)]


def _hop(problem: _Problem, z: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
    """Hop ``k`` from heights z (mm): a few heights re-drawn within the bounds (even k), or all
    of them shaken by HOP_SIGMA of the box depth (odd k)."""
    out = z.copy()
    if k % 2 == 0:
        size = min(len(z), int(rng.integers(HOP_SUBSET[0], HOP_SUBSET[1] + 1)))
        pick = rng.choice(len(z), size=size, replace=False)
        out[pick] = rng.uniform(problem.lo, problem.hi, len(pick))
    else:
        out += rng.normal(scale=HOP_SIGMA * (problem.hi - problem.lo), size=len(z))
    return np.clip(out, problem.lo, problem.hi)


def _unspiked(problem: _Problem, e: _Eval, smooth: FloatArray, limit: float) -> _Eval:
    """``e`` with the control heights that sit at a bound moved to the smooth fit's height, one
    at a time, where eq. 10 does not hold them there: a move is kept while eq. 10 stays within
    ``SPIKE_RTOL`` of ``e`` and within ``limit`` (the fit's eq. 10). What is left at a bound
    either the areas ask for or the smooth continuation reaches too; no spike is printed that
    no area asked for."""
    obj = _Objective(problem)
    current, _ = obj.at(e.z)
    budget = min(e.value * (1.0 + SPIKE_RTOL), limit)
    at_bound = np.flatnonzero((current.z <= problem.lo + AT_BOUND_MM)
                              | (current.z >= problem.hi - AT_BOUND_MM))
    for j in at_bound:
        z = current.z.copy()
        z[j] = smooth[j]
        trial, _ = obj.at(z)
        if trial.value <= budget:
            current = trial
    return current


def least_squares(tip: TipShape, areas: Sequence[ContactArea | ArrayLike],
                  degree: tuple[int, int] = bezier.DEFAULT_DEGREE,
                  resolution: tuple[int, int] = DEFAULT_RESOLUTION,
                  smoothing: float = LSQ_TIE_BREAK) -> Design:
    """The bounded least-squares fit of a primitive's areas (:func:`bounded_fit`), with its
    residuals by eq. 3: the baseline beside flat that says what SQP on eq. 10 buys over a plain
    fit. ``smoothing=SMOOTHING`` gives the smooth fit the design returns uncovered control
    heights to."""
    degree = (int(degree[0]), int(degree[1]))
    problem, _ = _problem(areas, tip, degree, resolution, "analytic", DEFAULT_MAX_ITER,
                          DEFAULT_FTOL)
    pts = [problem.areas.points[problem.areas.owner == k] for k in range(problem.areas.count)]
    z = bounded_fit(problem.surface, pts, problem.lo, problem.hi, smoothing=float(smoothing))
    control = _control_from_z(tip, degree, z)
    res = residuals(control, areas, tip, resolution)
    return Design(control=control, tip=tip, residuals=res, objective=float(res.sum()),
                  status="bounded least-squares fit", gradient="none")


def _canonical(areas: Sequence[FloatArray]) -> list[int]:
    """A canonical order of the areas (by content): the design does not depend on the order
    they are given in, exactly, not only up to the optimiser's rounding."""
    return sorted(range(len(areas)), key=lambda k: (len(areas[k]),
                                                    tuple(areas[k].sum(axis=0).round(9)),
                                                    areas[k].tobytes()))


def _problem(areas: Sequence[ContactArea | ArrayLike], tip: TipShape, degree: tuple[int, int],
             resolution: tuple[int, int], gradient: str, max_iter: int, ftol: float
             ) -> tuple[_Problem, list[int]]:
    """The checked design problem, its areas in canonical order, and that order."""
    if not isinstance(tip, TipShape):
        raise FingertipError(f"Expected tip to be a TipShape, got {type(tip).__name__}")
    if len(areas) == 0:
        raise FingertipError("Expected at least one contact area in the primitive, got none")
    if gradient not in ("analytic", "finite-difference"):
        raise FingertipError(f"Expected gradient 'analytic' or 'finite-difference', got "
                             f"{gradient!r}")
    degree = (int(degree[0]), int(degree[1]))
    given = [_area_points(a, k, tip) * MM for k, a in enumerate(areas)]
    _check_resolution(given, resolution)
    order = _canonical(given)
    half = tip.depth * MM / 2
    problem = _Problem(surface=_Surface(tip, degree, resolution),
                       areas=_Areas.stack([given[k] for k in order]), lo=-half, hi=half,
                       gradient=gradient, max_iter=int(max_iter), ftol=float(ftol))
    return problem, order


def design(
    areas: Sequence[ContactArea | ArrayLike],
    tip: TipShape,
    degree: tuple[int, int] = bezier.DEFAULT_DEGREE,
    resolution: tuple[int, int] = DEFAULT_RESOLUTION,
    gradient: str = "analytic",
    max_iter: int = DEFAULT_MAX_ITER,
    ftol: float = DEFAULT_FTOL,
    strict: bool = True,
    rng: np.random.Generator | int | None = 0,
    hops: int = BASIN_HOPS,
) -> Design:
    """Optimise one fingertip surface for a contact primitive (eq. 10) by SLSQP from several
    starts; never worse than the bounded least-squares fit.

    Parameters
    ----------
    areas : the primitive's member contact areas, (n_i, 3) float each, in contact frames.
    tip : the pad's box (its footprint bounds the surface, eq. 8; the heights stay in
        ``|z| ≤ h/2``, so by the convex-hull property the surface lies in the box the areas were
        extracted from).
    degree : Bézier degree, default (3, 3) (16 control points, Section IV-B).
    resolution : surface discretisation seeding the closest-point search (module doc).
    gradient : ``"analytic"`` (exact, default) or ``"finite-difference"`` (SLSQP's own).
    max_iter, ftol : SLSQP budget and tolerance (objective in mm²).
    strict : raise ``FingertipError`` when the best start did not converge (default). With
        ``strict=False`` the unconverged design is returned with ``converged=False``.
    rng : seed of the basin hops (the same seed, the same design).
    hops : basin hops after the starts (``BASIN_HOPS``, why there): a count, not a time budget,
        so the same seed gives the same design; hop k draws the same perturbation whatever the
        count, and the best is kept, so more hops are never worse (bench/fingertip.py measures
        what each costs and gains).

    Returns
    -------
    Design, with ``lsq_objective`` (eq. 10 of the bounded least-squares fit, which the design
    never exceeds) and ``start_objectives`` (eq. 10 reached from each start, in the order of
    ``start_names``).
    """
    t0 = time.perf_counter()
    if isinstance(hops, bool) or int(hops) != hops or hops < 0:
        raise FingertipError(f"Expected hops to be a count ≥ 0, got {hops!r}")
    degree = (int(degree[0]), int(degree[1]))
    problem, order = _problem(areas, tip, degree, resolution, gradient, max_iter, ftol)
    pts = [problem.areas.points[problem.areas.owner == k] for k in range(problem.areas.count)]
    surface, half = problem.surface, problem.hi
    fit = bounded_fit(surface, pts, -half, half, smoothing=LSQ_TIE_BREAK)
    smooth = bounded_fit(surface, pts, -half, half)
    fit_eval, _ = _Objective(problem).at(fit)
    results, names, evaluations = [], [], 0
    for name, z0 in _starts(problem, pts, fit, smooth):
        solution, count = _solve(problem, z0)
        results.append(solution)
        names.append(name)
        evaluations += count
    # the best certified start (a lower uncertified one would make a strict design fail)
    best = min(results, key=lambda r: (not r.converged, r.best.value))
    best, hopped, count = _basin_hops(problem, best, int(hops), np.random.default_rng(rng))
    results += hopped
    names += [f"hop {k + 1}" for k in range(len(hopped))]
    evaluations += count
    chosen = _unspiked(problem, best.best, smooth, fit_eval.value)
    status, converged = best.status, best.converged
    moved = int(np.count_nonzero(chosen.z != best.best.z))
    if moved:  # off the certified point, within SPIKE_RTOL of it: say so
        status = (f"{status}; {moved} control height(s) at a bound eq. 10 does not hold moved to "
                  f"the smooth fit (eq. 10 +{chosen.value - best.best.value:.3g} mm²)")
    if chosen.value > fit_eval.value:  # cannot happen: the fit is a start, solving only descends
        chosen, status, converged = fit_eval, "bounded least-squares fit (no start beat it)", True
    if strict and not converged:
        raise FingertipError(f"fingertip design did not converge: {status}")
    gam = chosen.gam[np.argsort(order)]  # back to the input order
    return Design(
        control=_control_from_z(tip, degree, chosen.z), tip=tip, residuals=gam / (MM * MM),
        objective=float(gam.sum()) / (MM * MM), converged=converged, status=status,
        iterations=sum(r.iterations for r in results), evaluations=evaluations,
        seconds=time.perf_counter() - t0, initial_objective=fit_eval.value / (MM * MM),
        gradient=gradient, lsq_objective=fit_eval.value / (MM * MM),
        start_objectives=tuple(r.best.value / (MM * MM) for r in results),
        start_names=tuple(names))


def _basin_hops(problem: _Problem, best: _Solution, hops: int, gen: np.random.Generator
                ) -> tuple[_Solution, list[_Solution], int]:
    """``hops`` seeded basin hops from ``best`` (:func:`_hop`: hop k draws the same
    perturbation whatever the count), each solved; the best certified solution kept. Returns
    it, every hop's solution and the evaluations they took."""
    solutions, evaluations = [], 0
    for k in range(hops):
        solution, count = _solve(problem, _hop(problem, best.best.z, k, gen))
        solutions.append(solution)
        evaluations += count
        if solution.best.value < best.best.value and solution.converged:
            best = solution
    return best, solutions, evaluations


def refine(
    areas: Sequence[ContactArea | ArrayLike],
    tip: TipShape,
    control: ArrayLike,
    resolution: tuple[int, int] = DEFAULT_RESOLUTION,
    gradient: str = "analytic",
    max_iter: int = DEFAULT_MAX_ITER,
    ftol: float = DEFAULT_FTOL,
) -> Design:
    """Eq. 10 minimised from one given surface (both stages of :func:`design`, no other starts,
    no smoothing of the result): a user's own surface improved, or the local optimum that one
    start reaches (bench/fingertip.py measures the default starts against many random ones).

    Parameters
    ----------
    control : (m+1, n+1, 3) float, a height field on the regular x-y grid of the footprint,
        heights within ``|z| ≤ h/2`` (clipped to them).
    """
    t0 = time.perf_counter()
    c = bezier.check_control(control)
    degree = (c.shape[0] - 1, c.shape[1] - 1)
    reg = bezier.regular_control(tip.width, tip.length, degree)
    if not np.allclose(c[:, :, :2], reg[:, :, :2], rtol=0, atol=1e-12):
        raise FingertipError("Expected control points on the regular x-y grid of the footprint")
    problem, order = _problem(areas, tip, degree, resolution, gradient, max_iter, ftol)
    solution, count = _solve(problem, c[:, :, 2].reshape(-1) * MM)
    gam = solution.best.gam[np.argsort(order)]
    return Design(
        control=_control_from_z(tip, degree, solution.best.z), tip=tip,
        residuals=gam / (MM * MM), objective=float(gam.sum()) / (MM * MM),
        converged=solution.converged, status=solution.status, iterations=solution.iterations,
        evaluations=count, seconds=time.perf_counter() - t0, gradient=gradient)


def flat(tip: TipShape, areas: Sequence[ContactArea | ArrayLike] = (),
         degree: tuple[int, int] = bezier.DEFAULT_DEGREE,
         resolution: tuple[int, int] = DEFAULT_RESOLUTION) -> Design:
    """The paper's baseline: a flat fingertip (uniform control grid, every z = 0), with its
    residuals against ``areas`` if given."""
    control = bezier.regular_control(tip.width, tip.length, degree)
    res = (residuals(control, areas, tip, resolution) if len(areas) else np.zeros(0))
    return Design(control=control, tip=tip, residuals=res, objective=float(res.sum()),
                  status="flat baseline", gradient="none")
