"""Benchmark: the fast planner against the reference Algorithm 2 (per-candidate extract_area
and difference), same grid, centres and seed, in the same run; then the fast planner alone at
the issue's target grid (L = 3, iter = 16).

Meshes: three 16 k-face YCB scans from ../shared/meshes (not shipped with the product).
Pairs: a designed pair (fingertips I and III of the shipped training catalog: corner and
curved) and the flat pair. Final line: one JSON object with the figures.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import trimesh

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.clustering import cluster
from tipforge.contact import TipShape, difference_matrix
from tipforge.fingertip import design, flat
from tipforge.planner import PlannerParams, plan
from tipforge.training import catalog_areas

MESHES = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "ycb"
OBJECTS = ("005_tomato_soup_can", "006_mustard_bottle", "056_tennis_ball")


def main() -> None:
    if not MESHES.is_dir():
        sys.exit(f"bench/planner.py needs the shared test meshes at {MESHES}")
    tip = TipShape()
    areas = catalog_areas(load_catalog(shipped_catalog("training")), tip, 1e6, seed=0)
    labels = cluster(difference_matrix([a.area for a in areas]), 3).labels
    designs = [design([a.area.points for a, lab in zip(areas, labels, strict=True) if lab == c],
                      tip) for c in range(3)]
    pairs = {"I-III": (designs[0], designs[2]), "flat-flat": (flat(tip), flat(tip))}
    same_grid = PlannerParams(iterations=12, levels=3)
    target = PlannerParams(iterations=16, levels=3)
    print(f"{'object':<22} {'pair':<10} {'faces':>6} {'fast s':>8} {'ref s':>8} {'ratio':>7} "
          f"{'cand/s fast':>12} {'cand/s ref':>11} {'cost fast':>11} {'cost ref':>11} "
          f"{'iter16 s':>9}", flush=True)
    rows = []
    for name in OBJECTS:
        mesh = trimesh.load(MESHES / f"{name}.ply", force="mesh")
        for pair, (a, b) in pairs.items():
            fast = plan(mesh, a, b, same_grid, rng=0)
            ref = plan(mesh, a, b, same_grid, rng=0, method="reference")
            big = plan(mesh, a, b, target, rng=0)
            cand = sum(c["evaluated"] for c in fast.levels)
            row = {"object": name, "pair": pair, "faces": len(mesh.faces),
                   "fast_s": fast.seconds, "reference_s": ref.seconds,
                   "ratio": ref.seconds / fast.seconds, "candidates": cand,
                   "fast_cost": fast.cost, "reference_cost": ref.cost,
                   "equal": bool(abs(fast.cost - ref.cost) <= 1e-9 * max(ref.cost, 1e-300)),
                   "iter16_s": big.seconds}
            rows.append(row)
            print(f"{name:<22} {pair:<10} {len(mesh.faces):>6} {fast.seconds:>8.2f} "
                  f"{ref.seconds:>8.2f} {row['ratio']:>6.1f}x {cand / fast.seconds:>12.0f} "
                  f"{cand / ref.seconds:>11.0f} {fast.cost:>11.4g} {ref.cost:>11.4g} "
                  f"{big.seconds:>9.2f}", flush=True)
    print(json.dumps({"bench": "planner", "grid": {"levels": 3, "iterations": 12},
                      "min_ratio": round(min(r["ratio"] for r in rows), 2),
                      "all_costs_equal": all(r["equal"] for r in rows),
                      "max_iter16_s": round(max(r["iter16_s"] for r in rows), 2),
                      "rows": [{k: (round(v, 4) if isinstance(v, float) and k.endswith("_s")
                                    else v) for k, v in r.items()} for r in rows]}))


if __name__ == "__main__":
    main()
