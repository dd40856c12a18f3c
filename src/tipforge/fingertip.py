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
many local optima), the best kept: the design is never worse than the fit. This module checks
the input, builds the problem and returns the :class:`Design`; :mod:`tipforge.fingertip_sqp`
solves it (its two stages from each start, and the return of control heights no area holds at
a bound to the smooth continuation).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from tipforge import bezier, defaults
from tipforge.checks import FloatArray, check_points
from tipforge.contact import ContactArea, TipShape
from tipforge.defaults import MAX_BASIN_HOPS, MIN_AREA_POINTS
from tipforge.errors import TipforgeError
from tipforge.fingertip_sqp import (
    MM,
    Areas,
    Eval,
    Objective,
    Problem,
    Solution,
    Surface,
    bounded_fit,
    search,
    solve,
    unspiked,
)
from tipforge.fingertip_sqp import SMOOTHING as SMOOTHING  # least_squares(smoothing=SMOOTHING)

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
#: Smoothness weight of the least-squares baseline: only a tie-break for control heights no
#: area point sees at all (their basis columns are zero); it moves the fit of a fully covered
#: surface by ~1e-7 mm (tests/test_fingertip.py), so the baseline is the best bounded z-only
#: least-squares fit.
LSQ_TIE_BREAK = 1e-12
#: Basin hops after the starts (``defaults.BASIN_HOPS``, why there).
BASIN_HOPS = defaults.BASIN_HOPS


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
        Wall time of the design (not part of its equality: a cache key holds what a design
        is, not how fast it was made).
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
    seconds: float = field(default=0.0, compare=False)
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
    surface = Surface(tip, degree, resolution)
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
    z = bounded_fit(problem.surface, problem.areas.split(), problem.lo, problem.hi,
                    smoothing=float(smoothing))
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
             ) -> tuple[Problem, list[int]]:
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
    problem = Problem(surface=Surface(tip, degree, resolution),
                      areas=Areas.stack([given[k] for k in order]), lo=-half, hi=half,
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
    hops = _hop_count(hops)
    degree = (int(degree[0]), int(degree[1]))
    problem, order = _problem(areas, tip, degree, resolution, gradient, max_iter, ftol)
    pts, fit, smooth = _fits(problem)
    fit_eval, _ = Objective(problem).at(fit)
    found = search(problem, pts, fit, smooth, hops, rng)
    chosen, status, converged = _chosen(problem, found.best, smooth, fit_eval)
    if strict and not converged:
        raise FingertipError(f"fingertip design did not converge: {status}")
    gam = chosen.gam[np.argsort(order)]  # back to the input order
    return Design(
        control=_control_from_z(tip, degree, chosen.z), tip=tip, residuals=gam / (MM * MM),
        objective=float(gam.sum()) / (MM * MM), converged=converged, status=status,
        iterations=sum(r.iterations for r in found.solutions), evaluations=found.evaluations,
        seconds=time.perf_counter() - t0, initial_objective=fit_eval.value / (MM * MM),
        gradient=gradient, lsq_objective=fit_eval.value / (MM * MM),
        start_objectives=tuple(r.best.value / (MM * MM) for r in found.solutions),
        start_names=found.names)


def _hop_count(hops: int) -> int:
    """``hops`` as an int, if it is a count ≥ 0 and at most ``MAX_BASIN_HOPS`` (an integral
    float is one, a bool is not)."""
    if isinstance(hops, bool) or int(hops) != hops or hops < 0:
        raise FingertipError(f"Expected hops to be a count ≥ 0, got {hops!r}")
    if hops > MAX_BASIN_HOPS:
        raise FingertipError(f"Expected hops to be a count ≤ {MAX_BASIN_HOPS} "
                             f"(defaults.MAX_BASIN_HOPS), got {hops!r}")
    return int(hops)


def _fits(problem: Problem) -> tuple[list[FloatArray], FloatArray, FloatArray]:
    """The problem's areas, (n_i, 3) float each, with their bounded least-squares fit (the
    baseline and first start) and its smooth variant (the continuation uncovered heights
    return to), (m·n,) float each; all mm."""
    pts = problem.areas.split()
    fit = bounded_fit(problem.surface, pts, problem.lo, problem.hi, smoothing=LSQ_TIE_BREAK)
    smooth = bounded_fit(problem.surface, pts, problem.lo, problem.hi)
    return pts, fit, smooth


def _chosen(problem: Problem, best: Solution, smooth: FloatArray, fit: Eval
            ) -> tuple[Eval, str, bool]:
    """The surface a design returns, its status and whether it converged: the best solution
    with the control heights no area holds at a bound moved to the smooth fit ``smooth``,
    (m·n,) float (:func:`unspiked`, told in the status), never worse than the bounded
    least-squares fit ``fit``."""
    chosen = unspiked(problem, best.best, smooth, fit.value)
    status, converged = best.status, best.converged
    moved = int(np.count_nonzero(chosen.z != best.best.z))
    if moved:  # off the certified point, within SPIKE_RTOL of it: say so
        status = (f"{status}; {moved} control height(s) at a bound eq. 10 does not hold moved to "
                  f"the smooth fit (eq. 10 +{chosen.value - best.best.value:.3g} mm²)")
    if chosen.value > fit.value:  # cannot happen: the fit is a start, solving only descends
        chosen, status, converged = fit, "bounded least-squares fit (no start beat it)", True
    return chosen, status, converged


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
    solution, count = solve(problem, c[:, :, 2].reshape(-1) * MM)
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
