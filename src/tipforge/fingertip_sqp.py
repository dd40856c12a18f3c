"""The SQP of eq. 10: one fingertip surface's control heights minimised against its areas.

:func:`tipforge.fingertip.design` checks the input and builds the :class:`Problem`; this module
solves it. Its parts: the discretised height-field surface and γ against it with its exact
gradient (:class:`Surface`), the bounded least-squares fit (:func:`bounded_fit`), the two stages
from one start (:func:`solve`), the starts and seeded basin hops (:func:`search`), and the
return of unheld bounded heights to the smooth fit (:func:`unspiked`). Everything is in
millimetres (``MM``) so that SLSQP's tolerances apply to a well-scaled objective.

From each start, two stages:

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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree

from tipforge import bezier
from tipforge.checks import FloatArray
from tipforge.contact import TipShape

#: Internal length unit of the optimisation: millimetres.
MM = 1e3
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
#: Weight of the smoothness term of the smooth least-squares fit (a start, and the continuation
#: that uncovered control heights return to): the sum of squared second differences of the
#: control heights (mm²) next to the fit's mean squared residuals (mm²). A control height that
#: few points of the areas see, or none, follows the smooth continuation of the surface instead
#: of running to a bound. It is a trade, not a tie-break: on a fully covered random height field
#: it moves control heights by millimetres, which is why the least-squares baseline uses
#: ``tipforge.fingertip.LSQ_TIE_BREAK``.
SMOOTHING = 1e-4
#: A basin hop (``defaults.BASIN_HOPS``, why there) re-draws 2-5 control heights within the
#: bounds (``HOP_SUBSET``, inclusive; even hops), or shakes all of them by ``HOP_SIGMA`` of the
#: box depth (odd hops).
HOP_SUBSET = (2, 5)
HOP_SIGMA = 0.25
#: A control height this close to a bound (mm) is "at" it.
AT_BOUND_MM = 1e-6
#: Eq. 10 a design may give up (relative) to move control heights off a bound that the areas
#: barely hold, back to the smooth continuation: 0.1 %, a hundredth of the spread between
#: starts measured on the training primitives, for a surface without printed spikes.
SPIKE_RTOL = 1e-3


class Surface:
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
        gam, grad, _ = self.evaluate(z, Areas.stack(areas), want_grad)
        return gam, grad

    def evaluate(self, z: FloatArray, areas: Areas, want_grad: bool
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
class Areas:
    """The areas of a primitive stacked: points (mm), the owner of each point and eq. 10's
    per-point weight 1/|C_i|.

    Attributes
    ----------
    points : (N, 3) float, mm.
    owner : (N,) int, the area of each point.
    sizes : (k,) int, |C_i| of each area.
    weight : (N,) float, 1/|C_i| of each point's area.
    count : k, the number of areas.
    """

    points: FloatArray
    owner: np.ndarray
    sizes: np.ndarray
    weight: FloatArray
    count: int

    @classmethod
    def stack(cls, areas: Sequence[FloatArray]) -> Areas:
        sizes = np.array([len(a) for a in areas])
        owner = np.repeat(np.arange(len(areas)), sizes)
        return cls(points=np.concatenate(areas), owner=owner, sizes=sizes,
                   weight=1.0 / sizes[owner], count=len(areas))

    def split(self) -> list[FloatArray]:
        """The areas again, (n_i, 3) float each (mm), in stacked order."""
        return [self.points[self.owner == k] for k in range(self.count)]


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


def bounded_fit(surface: Surface, areas: Sequence[FloatArray], lo: float, hi: float,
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


@dataclass(frozen=True)
class Problem:
    """One primitive's design problem: the surface, its areas (mm), the height bounds and the
    optimiser's settings."""

    surface: Surface
    areas: Areas
    lo: float
    hi: float
    gradient: str
    max_iter: int
    ftol: float

    @property
    def bounds(self) -> list[tuple[float, float]]:
        return [(self.lo, self.hi)] * self.surface.grid_basis.shape[1]


@dataclass(frozen=True)
class Eval:
    """Eq. 10 at z (mm²) with γ per area and the nearest-neighbour assignment it used.

    Attributes
    ----------
    z : (m·n,) float, control heights, mm.
    value : eq. 10, mm².
    gam : (k,) float, γ per area, mm².
    idx : (N,) int, the nearest grid point of every area point.
    """

    z: FloatArray
    value: float
    gam: FloatArray
    idx: np.ndarray


class Objective:
    """Eq. 10 for SLSQP, counting its evaluations and keeping the last one (stage 2 starts from
    the assignment stage 1 ended with: one nearest-neighbour pass per point z)."""

    def __init__(self, problem: Problem) -> None:
        self.problem, self.count = problem, 0
        self.last: Eval | None = None

    def at(self, z: FloatArray, want_grad: bool = False) -> tuple[Eval, FloatArray | None]:
        """Eq. 10 at z, (m·n,) float (mm), and its gradient if asked; without it, the last
        evaluation again when z is the same."""
        if not want_grad and self.last is not None and np.array_equal(self.last.z, z):
            return self.last, None
        self.count += 1
        gam, grad, idx = self.problem.surface.evaluate(z, self.problem.areas, want_grad)
        self.last = Eval(z=z.copy(), value=float(gam.sum()), gam=gam, idx=idx)
        return self.last, grad

    def value(self, z: FloatArray) -> float:
        return self.at(z)[0].value

    def value_and_grad(self, z: FloatArray) -> tuple[float, FloatArray | None]:
        e, grad = self.at(z, want_grad=True)
        return e.value, grad


@dataclass(frozen=True)
class Solution:
    """A design from one start: its evaluation, SLSQP iterations and the fixed-point verdict."""

    best: Eval
    iterations: int
    converged: bool
    status: str


def _stage1(obj: Objective, start: Eval) -> tuple[Eval, int]:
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


def _fixed_assignment_step(obj: Objective, e: Eval) -> tuple[FloatArray | None, int, str]:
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


def _stage2(obj: Objective, start: Eval) -> Solution:
    """Assign-and-solve rounds to a fixed point, the convergence certificate: fix the
    assignment, solve the quadratic, reassign, until reassigning no longer lowers eq. 10."""
    current, iterations = start, 0
    for rounds in range(1, MAX_ROUNDS + 1):
        z, nit, message = _fixed_assignment_step(obj, current)
        iterations += nit
        if z is None:
            return Solution(current, iterations, False,
                            f"SLSQP failed in round {rounds}: {message}")
        candidate, _ = obj.at(z)
        if candidate.value >= current.value * (1.0 - FIXED_POINT_RTOL):
            return Solution(current, iterations, True,
                            f"converged: nearest-neighbour assignment settled after {rounds} "
                            f"round{'s' if rounds > 1 else ''} of SLSQP")
        current = candidate
    return Solution(current, iterations, False, f"no fixed point within {MAX_ROUNDS} rounds")


def solve(problem: Problem, z0: FloatArray) -> tuple[Solution, int]:
    """Eq. 10 minimised from one start (both stages); never worse than the start. Returns the
    solution and the evaluations it took."""
    obj = Objective(problem)
    start, _ = obj.at(np.clip(z0, problem.lo, problem.hi))
    after1, nit = _stage1(obj, start)
    solution = _stage2(obj, after1)
    return Solution(solution.best, nit + solution.iterations, solution.converged,
                    solution.status), obj.count


def _starts(problem: Problem, areas: Sequence[FloatArray], fit: FloatArray,
            smooth: FloatArray) -> list[tuple[str, FloatArray]]:
    """The starts of a design: the bounded least-squares fit, its smooth variant, the flat
    surface and the mean of the member areas' own (smooth) fits."""
    own = np.mean([bounded_fit(problem.surface, [a], problem.lo, problem.hi) for a in areas],
                  axis=0)
    return [("least-squares", fit), ("smooth least-squares", smooth),
            ("flat", np.zeros_like(fit)), ("mean of own fits", own)]


def _hop(problem: Problem, z: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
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


def _basin_hops(problem: Problem, best: Solution, hops: int, gen: np.random.Generator
                ) -> tuple[Solution, list[Solution], int]:
    """``hops`` seeded basin hops from ``best`` (:func:`_hop`: hop k draws the same
    perturbation whatever the count), each solved; the best certified solution kept. Returns
    it, every hop's solution and the evaluations they took."""
    solutions, evaluations = [], 0
    for k in range(hops):
        solution, count = solve(problem, _hop(problem, best.best.z, k, gen))
        solutions.append(solution)
        evaluations += count
        if solution.best.value < best.best.value and solution.converged:
            best = solution
    return best, solutions, evaluations


@dataclass(frozen=True)
class Search:
    """Eq. 10 minimised from every start and basin hop of a design: the best certified
    solution, every solution and its name (starts, then hops) and the evaluations they took."""

    best: Solution
    solutions: tuple[Solution, ...]
    names: tuple[str, ...]
    evaluations: int


def search(problem: Problem, areas: Sequence[FloatArray], fit: FloatArray, smooth: FloatArray,
           hops: int, rng: np.random.Generator | int | None) -> Search:
    """Eq. 10 solved from each start (:func:`_starts`), then ``hops`` basin hops seeded by
    ``rng`` from the best certified start.

    Parameters
    ----------
    areas : the problem's areas, (n_i, 3) float each, mm.
    fit, smooth : (m·n,) float, the bounded least-squares fit and its smooth variant, mm.
    """
    results, names, evaluations = [], [], 0
    for name, z0 in _starts(problem, areas, fit, smooth):
        solution, count = solve(problem, z0)
        results.append(solution)
        names.append(name)
        evaluations += count
    # the best certified start (a lower uncertified one would make a strict design fail)
    best = min(results, key=lambda r: (not r.converged, r.best.value))
    best, hopped, count = _basin_hops(problem, best, hops, np.random.default_rng(rng))
    results += hopped
    names += [f"hop {k + 1}" for k in range(len(hopped))]
    evaluations += count
    return Search(best, tuple(results), tuple(names), evaluations)


def unspiked(problem: Problem, e: Eval, smooth: FloatArray, limit: float) -> Eval:
    """``e`` with the control heights that sit at a bound moved to the smooth fit's height, one
    at a time, where eq. 10 does not hold them there: a move is kept while eq. 10 stays within
    ``SPIKE_RTOL`` of ``e`` and within ``limit`` (the fit's eq. 10). What is left at a bound
    either the areas ask for or the smooth continuation reaches too; no spike is printed that
    no area asked for."""
    obj = Objective(problem)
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
