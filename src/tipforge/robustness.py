"""Robustness of a grasp (beyond the paper): a Monte Carlo over positioning error and friction,
and the paired test that says whether one fingertip pair is more robust than another.

Each sample moves the gripper relative to the object (a translation and a small rotation) and
draws a friction coefficient; the perturbed grasp is closed, settled and pulled in six
directions by the pull-test model (:mod:`tipforge.stability`: the paper's four and the
pointing, ±Y^F, along which gravity pulls in a top-down pick); the sample succeeds when it holds
the stated load in every one (the evaluate stage states the object's: its weight × the safety
factor, as the recommendation; the default here is the paper's 30 N dynamometer limit). The same
seed gives the same perturbations, so two fingertip pairs on one object meet identical errors:
their outcomes are paired, and "designed beats flat" is decided by an exact McNemar test on the
discordant pairs (samples where exactly one of the two holds), not by comparing two
proportions; beside it, a Wilcoxon signed-rank test on the paired per-sample least break forces
(each pull goes on past the load to the dynamometer's 30 N, or to where it can no longer be
the sample's least), which still separates two pairs when both hold a light object's load on
almost every sample.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from tipforge import bezier
from tipforge.checks import FloatArray
from tipforge.contact import DifferenceTarget
from tipforge.defaults import DYNAMOMETER_LIMIT, MIN_AREA_POINTS
from tipforge.equilibrium import Hold, Holds
from tipforge.errors import TipforgeError
from tipforge.fingertip import DEFAULT_RESOLUTION, Design
from tipforge.frames import random_rotation, rotation_about
from tipforge.sampling import PointCloud, centre_of_mass, sample_surface
from tipforge.stability import (
    GraspSpec,
    StabilityParams,
    as_grasp,
    break_forces,
    hold,
    pull_directions,
)

#: The positioning error: translation ~ N(0, σ²) per axis, 1 mm (a calibrated arm with a depth
#: camera), and rotation ~ N(0, σ²) about a uniform axis, 2°; the friction coefficient
#: ~ U(0.3, 0.8) (dry to clean rubber on plastic).
SIGMA_TRANSLATION = 0.001
SIGMA_ROTATION = float(np.deg2rad(2.0))
MU_RANGE = (0.3, 0.8)
#: How far a perturbed pad can move, for the surface kept around each contact: 5 σ of
#: translation (one in about 1.7 million per axis), and a rotation of 5 σ (10°) moves a point at
#: distance r from the grasp centre by 2 r sin 5° ≈ 0.17 r, taken as 0.2 r.
PERTURBATION_REACH_SIGMAS = 5.0
ROTATION_REACH_PER_METRE = 0.2
#: Confidence of the success probability's interval (Wilson score interval) and the level of the
#: paired test.
CONFIDENCE = 0.95
SIGNIFICANCE = 0.05


@dataclass(frozen=True)
class Robustness:
    """Monte Carlo over positioning error and friction (paired by seed across pairs):
    ``forces`` per sample the least break force over the six directions (N; a pull that
    holds ``pull`` stops there)."""

    success: float
    mean_force: float
    p5_force: float
    samples: int
    seed: int | None
    pull: float
    forces: FloatArray
    residuals: FloatArray
    success_interval: tuple[float, float] = (0.0, 1.0)


def wilson_interval(successes: int, samples: int, confidence: float = CONFIDENCE
                    ) -> tuple[float, float]:
    """Wilson's score interval of a binomial proportion (E. B. Wilson, JASA 22, 209-212,
    1927): good at the few dozen samples a robustness run draws and at proportions of 0 or 1,
    where the normal approximation collapses to a point."""
    from scipy.stats import norm

    if samples <= 0:
        return (0.0, 1.0)
    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / samples
    den = 1 + z * z / samples
    mid = (p + z * z / (2 * samples)) / den
    half = z * np.sqrt(p * (1 - p) / samples + z * z / (4 * samples * samples)) / den
    lo = 0.0 if successes == 0 else max(0.0, mid - half)  # exactly 0 and 1 at the ends
    hi = 1.0 if successes == samples else min(1.0, mid + half)
    return (float(lo), float(hi))


@dataclass(frozen=True)
class Paired:
    """The exact McNemar test of two pairs' outcomes on the same samples: ``only_a`` samples
    where only A held, ``only_b`` where only B did, the two-sided p-value, and the verdict:
    "better" (A holds significantly more often), "worse", "no significant difference", or "tie"
    (the outcomes agree on every sample: nothing to test)."""

    only_a: int
    only_b: int
    p_value: float
    verdict: str


def mcnemar(a: ArrayLike, b: ArrayLike, significance: float = SIGNIFICANCE) -> Paired:
    """Exact McNemar test (Q. McNemar, Psychometrika 12, 153-157, 1947; the binomial form for
    small samples): under "no difference" each discordant sample is A's with probability ½, so
    the two-sided p-value is ``min(1, 2 P(X ≤ min(b, c)))``, X ~ Binomial(b + c, ½)."""
    from scipy.stats import binom

    x, y = np.asarray(a, dtype=bool), np.asarray(b, dtype=bool)
    if x.shape != y.shape:
        raise TipforgeError(f"mcnemar: expected paired outcomes of one shape, got {x.shape} "
                            f"and {y.shape}")
    only_a, only_b = int(np.sum(x & ~y)), int(np.sum(~x & y))
    n = only_a + only_b
    if n == 0:
        return Paired(only_a=0, only_b=0, p_value=1.0, verdict="tie")
    p = float(min(1.0, 2.0 * binom.cdf(min(only_a, only_b), n, 0.5)))
    if p >= significance:
        verdict = "no significant difference"
    else:
        verdict = "better" if only_a > only_b else "worse"
    return Paired(only_a=only_a, only_b=only_b, p_value=p, verdict=verdict)


def wilcoxon(a: ArrayLike, b: ArrayLike, significance: float = SIGNIFICANCE) -> Paired:
    """Wilcoxon signed-rank test (F. Wilcoxon, Biometrics Bulletin 1, 80-83, 1945) of two
    pairs' per-sample least break forces on the same samples, two-sided (scipy's exact
    distribution where it applies, the normal approximation with tie correction past it):
    ``only_a``/``only_b`` count the samples where A's/B's force is the greater, samples of
    equal force (both at the load, both 0) carry no sign and are dropped (Wilcoxon's own
    rule); the verdict as :func:`mcnemar`'s ("tie": every sample equal), its direction the
    side of the greater signed-rank sum (not the median difference, which can disagree)."""
    from scipy.stats import wilcoxon as signed_rank

    x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if x.shape != y.shape:
        raise TipforgeError(f"wilcoxon: expected paired forces of one shape, got {x.shape} "
                            f"and {y.shape}")
    d = x - y
    only_a, only_b = int(np.sum(d > 0)), int(np.sum(d < 0))
    if only_a + only_b == 0:
        return Paired(only_a=0, only_b=0, p_value=1.0, verdict="tie")
    from scipy.stats import rankdata

    nonzero = d[d != 0]
    p = float(signed_rank(nonzero).pvalue)
    ranks = rankdata(np.abs(nonzero))  # the side of the greater rank sum is the one favoured
    favours_a = ranks[nonzero > 0].sum() > ranks[nonzero < 0].sum()
    if p >= significance:
        verdict = "no significant difference"
    else:
        verdict = "better" if favours_a else "worse"
    return Paired(only_a=only_a, only_b=only_b, p_value=p, verdict=verdict)


def perturbations(samples: int, rng: np.random.Generator | int | None,
                  sigma_translation: float = SIGMA_TRANSLATION,
                  sigma_rotation: float = SIGMA_ROTATION,
                  mu_range: tuple[float, float] = MU_RANGE) -> list[tuple[FloatArray,
                                                                             FloatArray, float]]:
    """Seeded samples of (rotation, translation, μ) of the gripper relative to the object (module
    doc). The same seed gives the same samples, so two fingertip pairs on one object are
    compared on identical perturbations (paired)."""
    gen = np.random.default_rng(rng)
    out = []
    for _ in range(int(samples)):
        axis = random_rotation(gen)[:, 0]
        rot = rotation_about(axis, float(gen.normal(scale=sigma_rotation)))
        out.append((rot, gen.normal(scale=sigma_translation, size=3),
                    float(gen.uniform(*mu_range))))
    return out


def _nearby(cloud: PointCloud, g: GraspSpec, tip: Design, params: StabilityParams
            ) -> PointCloud:
    """The surface any perturbed pad can see: pad reach, the pull, the raster's reach, five σ
    of translation and the rotation's lever arm around each contact."""
    centre = 0.5 * (g.c1 + g.c2)
    reach = (float(np.linalg.norm(tip.tip.half_extents)) + params.max_displacement
             + params.raster_reach + PERTURBATION_REACH_SIGMAS * SIGMA_TRANSLATION
             + float(np.linalg.norm(g.c1 - centre)) * (ROTATION_REACH_PER_METRE + 0.5))
    near = np.zeros(len(cloud), dtype=bool)
    for c in (g.c1, g.c2):
        near |= np.linalg.norm(cloud.points - c, axis=1) <= reach
    return PointCloud(points=cloud.points[near], normals=cloud.normals[near])


def _residual(h: Hold, targets: list[DifferenceTarget], tip: Design) -> float:
    """The perturbed contacts' summed γ against the two fingertips (NaN with a sparse area):
    each contact area (eq. 1-2) is the facing samples under its pad, in the pad's frame."""
    r = 0.0
    for target, pad in zip(targets, h.pads, strict=True):
        local = pad.raster.points
        keep = np.all(np.abs(local) <= tip.tip.half_extents, axis=1)
        r += target.gammas([local[keep]])[0] if keep.sum() >= MIN_AREA_POINTS else np.nan
    return float(r)


def robustness(mesh: trimesh.Trimesh, grasp: Any, tip_a: Design, tip_b: Design,
               params: StabilityParams | None = None, samples: int = 200,
               rng: np.random.Generator | int | None = None,
               pull: float = DYNAMOMETER_LIMIT, com: Any = None,
               stop_at: float | None = None) -> Robustness:
    """Monte Carlo over positioning error and friction (module doc): the probability that the
    perturbed grasp resists ``pull`` newtons in every one of the six directions, with its Wilson
    interval, the mean and 5th percentile of the least break force, each sample's force (paired
    across pairs) and the residual γ of its perturbed contacts. Each pull stops once it holds
    ``stop_at`` (default the greater of ``pull`` and the paper's 30 N dynamometer limit), so a
    sample's force at or above it is a lower bound of its break force (what a dynamometer that
    stops there reads), and below it the forces still rank two pairs where both hold a light
    object's load (the Wilcoxon test). The default load is the dynamometer limit; the evaluate
    stage states the object's own (its weight × the safety factor). Every sample's grasp is
    settled and pulled in one batch (:class:`tipforge.equilibrium.Holds`), and a sample's pull
    also stops once it resists the least of that sample's finished pulls, which leaves its
    least force as it is (``least`` of :func:`tipforge.stability.break_forces`)."""
    params = params or StabilityParams()
    g = as_grasp(grasp)
    seed = None if rng is None or isinstance(rng, np.random.Generator) else int(rng)
    gen = np.random.default_rng(rng)
    centre_of_mass_ = centre_of_mass(mesh) if com is None else np.asarray(com, dtype=float)
    cloud = _nearby(sample_surface(mesh, params.density, gen), g, tip_a, params)
    on1, on2 = (tip_b, tip_a) if g.swapped else (tip_a, tip_b)
    targets = [DifferenceTarget(bezier.discretise(t.control, DEFAULT_RESOLUTION))
               for t in (on1, on2)]
    held: list[Hold] = []
    which: list[int] = []
    for i, moved in enumerate(_perturbed(g, perturbations(samples, gen))):
        try:
            held.append(hold(cloud, moved[0], tip_a, tip_b, params, None, centre_of_mass_,
                             moved[1]))
            which.append(i)
        except TipforgeError:  # the pointing turned parallel to a normal, a pad off the object
            continue
    forces, resid = np.zeros(int(samples)), np.full(int(samples), np.nan)
    if held:
        dirs = np.stack([pull_directions(h) for h in held])
        stop = max(float(pull), DYNAMOMETER_LIMIT) if stop_at is None else float(stop_at)
        f, _, _ = break_forces(Holds(held), dirs, params, hold_at=stop, least=True)
        forces[which] = f.min(axis=1)
        resid[which] = [_residual(h, targets, on1) for h in held]
    held_count = int(np.sum(forces >= pull))
    return Robustness(success=held_count / len(forces), mean_force=float(forces.mean()),
                      p5_force=float(np.percentile(forces, 5)), samples=int(samples),
                      seed=seed, pull=float(pull), forces=forces, residuals=resid,
                      success_interval=wilson_interval(held_count, len(forces)))


def _perturbed(g: GraspSpec, samples: list[tuple[FloatArray, FloatArray, float]]
               ) -> list[tuple[GraspSpec, float]]:
    """The grasp moved by each perturbation (rotation about the contacts' midpoint, then the
    translation), with its friction coefficient."""
    centre = 0.5 * (g.c1 + g.c2)
    return [(GraspSpec(c1=rot @ (g.c1 - centre) + centre + shift,
                       c2=rot @ (g.c2 - centre) + centre + shift, n1=rot @ g.n1,
                       n2=rot @ g.n2, pointing=rot @ g.pointing, swapped=g.swapped), mu)
            for rot, shift, mu in samples]
