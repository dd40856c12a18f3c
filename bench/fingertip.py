"""Benchmark: the fingertip design against its local optima and its baselines, in the same run.

For every case (the shipped training catalog's primitives, and synthetic primitives: edges and
corners of several angles, cylinders and spheres of several radii, each with boxes 20-40 mm
deep) it prints eq. 10 of

- the default design (its starts: the bounded least-squares fit, its smooth variant, flat, the
  mean of the member areas' own fits; then ``BASIN_HOPS`` seeded basin hops),
- the best of ``--starts`` (default 50) random starts, heights uniform within the box, each
  minimised to its local optimum by the same two stages (:func:`tipforge.fingertip.refine`),
- the bounded least-squares fit and the flat fingertip (the baselines of Fig 7),

with the ratio default / best random (target: ≤ 1.01 on every case), the spread of the default's
starts, and the design's time against the fit's. Final line: one JSON object with the figures.

With ``--hops-curve 0,6,12,24`` it also designs every case at each of those basin-hop counts
(the same seed) and prints the curve a designer chooses by: hops → worst and median ratio to
the best random start, and the design's median and longest seconds.

    python bench/fingertip.py [--starts 50] [--quick] [--hops-curve 0,6,12,24]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from tipforge import bezier
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.clustering import cluster
from tipforge.contact import TipShape, difference_matrix
from tipforge.defaults import BASIN_HOPS
from tipforge.fingertip import design, flat, least_squares, refine
from tipforge.synthetic import primitive_areas
from tipforge.training import catalog_areas

SYNTHETIC = [("edge", 60.0), ("edge", 90.0), ("edge", 120.0),
             ("corner", 60.0), ("corner", 90.0), ("corner", 110.0),
             ("cylinder", 0.005), ("cylinder", 0.01), ("cylinder", 0.02),
             ("sphere", 0.005), ("sphere", 0.01), ("sphere", 0.02)]
DEPTHS = (0.02, 0.03, 0.04)
TARGET = 1.01


def _cases(quick: bool) -> list[tuple[str, TipShape, list[np.ndarray]]]:
    tip = TipShape()
    areas = catalog_areas(load_catalog(shipped_catalog("training")), tip, 1e6, seed=0)
    labels = cluster(difference_matrix([a.area for a in areas]), 3).labels
    out = []
    for c in range(3):
        members = [a for a, lab in zip(areas, labels, strict=True) if lab == c]
        out.append((f"training {members[0].label} ({len(members)})", tip,
                    [a.area.points for a in members]))
    kinds = SYNTHETIC[::3] if quick else SYNTHETIC
    for depth in (DEPTHS[::2] if quick else DEPTHS):
        box = TipShape(depth=depth)
        for kind, size in kinds:
            shown = f"{size:g}°" if kind in ("edge", "corner") else f"r {size * 1e3:g} mm"
            out.append((f"{kind} {shown}, box {depth * 1e3:g} mm", box,
                        primitive_areas(kind, size, box)))
    return out


def _best_random(areas: list[np.ndarray], tip: TipShape, starts: int, seed: int
                 ) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    best, t0 = np.inf, time.perf_counter()
    for _ in range(starts):
        control = bezier.regular_control(tip.width, tip.length)
        control[:, :, 2] = rng.uniform(-tip.depth / 2, tip.depth / 2, (4, 4))
        d = refine(areas, tip, control)
        best = min(best, d.objective)
    return best, time.perf_counter() - t0


def _at_hops(areas: list[np.ndarray], tip: TipShape, hops: int, best_random: float
             ) -> dict[str, float]:
    """The design with ``hops`` basin hops (seed 0): its ratio to the best random start and
    its seconds."""
    d = design(areas, tip, hops=hops)
    return {"ratio": round(d.objective / best_random, 5), "seconds": round(d.seconds, 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=50)
    parser.add_argument("--quick", action="store_true",
                        help="a third of the synthetic kinds, boxes 20 and 40 mm only")
    parser.add_argument("--hops-curve", default="",
                        help="comma-separated basin-hop counts to design every case with too")
    args = parser.parse_args()
    curve_hops = [int(h) for h in args.hops_curve.split(",") if h.strip()]
    print(f"{'case':<34} {'design':>9} {'random':>9} {'ratio':>7} {'lsq':>9} {'flat':>9} "
          f"{'spread':>7} {'design s':>8} {'lsq s':>7} {'random s':>8}   (eq. 10, mm²)")
    rows = []
    for k, (name, tip, areas) in enumerate(_cases(args.quick)):
        d = design(areas, tip)
        t0 = time.perf_counter()
        fit = least_squares(tip, areas)
        fit_s = time.perf_counter() - t0
        base = flat(tip, areas)
        rand, rand_s = _best_random(areas, tip, args.starts, seed=k)
        ratio = d.objective / rand
        spread = (max(d.start_objectives) - min(d.start_objectives)) / min(d.start_objectives)
        print(f"{name:<34} {d.objective * 1e6:>9.4f} {rand * 1e6:>9.4f} {ratio:>7.4f} "
              f"{fit.objective * 1e6:>9.4f} {base.objective * 1e6:>9.3f} {spread:>7.3f} "
              f"{d.seconds:>8.2f} {fit_s:>7.3f} {rand_s:>8.1f}", flush=True)
        rows.append({"case": name, "design_mm2": d.objective * 1e6,
                     "best_random_mm2": rand * 1e6, "ratio": round(ratio, 5),
                     "lsq_mm2": fit.objective * 1e6, "flat_mm2": base.objective * 1e6,
                     "start_spread": round(spread, 4), "design_s": round(d.seconds, 3),
                     "random_s": round(rand_s, 3),
                     "never_worse_than_lsq": d.objective <= fit.objective,
                     "curve": {h: _at_hops(areas, tip, h, rand) for h in curve_hops}})
    worst = max(r["ratio"] for r in rows)
    print(f"worst default / best-of-{args.starts}-random ratio {worst:.4f} "
          f"(target ≤ {TARGET}); cases over target: "
          f"{sum(r['ratio'] > TARGET for r in rows)} of {len(rows)}")
    curve = []
    for h in curve_hops:
        ratios = [r["curve"][h]["ratio"] for r in rows]
        secs = [r["curve"][h]["seconds"] for r in rows]
        curve.append({"hops": h, "worst_ratio": max(ratios), "median_ratio": float(
            np.median(ratios)), "within_1pct": sum(x <= TARGET for x in ratios),
            "median_s": float(np.median(secs)), "max_s": max(secs)})
        c = curve[-1]
        print(f"hops {h:>3}{' (default)' if h == BASIN_HOPS else '':<10} worst ratio "
              f"{c['worst_ratio']:.4f}, median {c['median_ratio']:.4f}, within 1 % on "
              f"{c['within_1pct']} of {len(rows)}; seconds median {c['median_s']:.2f}, max "
              f"{c['max_s']:.2f}")
    print(json.dumps({"bench": "fingertip", "starts": args.starts, "worst_ratio": worst,
                      "hops_curve": curve,
                      "cases_over_target": sum(r["ratio"] > TARGET for r in rows),
                      "all_never_worse_than_lsq": all(r["never_worse_than_lsq"] for r in rows),
                      "cases": rows}))


if __name__ == "__main__":
    main()
