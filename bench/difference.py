"""Benchmark: difference_matrix (one KD-tree per area, batched queries) against a plain
pairwise loop that rebuilds a KD-tree for every pair, measured in the same run.

Instances: the 12 training contact areas of the shipped catalog, and 200 areas sampled at random
contacts on the shipped benchmark objects. Final line: one JSON object with the figures.
"""

from __future__ import annotations

import json
import time

import numpy as np

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.contact import TipShape, difference, difference_matrix, extract_area
from tipforge.errors import TipforgeError
from tipforge.sampling import sample_surface
from tipforge.shapes import build_mesh
from tipforge.training import catalog_areas


def pairwise_loop(areas: list[np.ndarray]) -> np.ndarray:
    """The straightforward baseline: difference() per pair, a new KD-tree each time."""
    n = len(areas)
    out = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1, n):
            out[i, j] = out[j, i] = difference(areas[i], areas[j])
    return out


def benchmark_areas(count: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    tip = TipShape()
    clouds = [sample_surface(build_mesh(o), 1e6, rng)
              for o in load_catalog(shipped_catalog("benchmark")).objects]
    areas: list[np.ndarray] = []
    while len(areas) < count:
        cloud = clouds[rng.integers(len(clouds))]
        k = rng.integers(len(cloud))
        try:
            a = extract_area(cloud.points, cloud.normals, cloud.points[k], cloud.normals[k],
                             rng.normal(size=3), tip)
        except TipforgeError:
            continue
        areas.append(a.points)
    return areas


def best_of(fn, repeats: int) -> tuple[float, np.ndarray]:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    training = [a.area.points for a in catalog_areas(
        load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)]
    instances = {"training (12)": training, "benchmark (200)": benchmark_areas(200)}
    figures = {}
    print(f"{'instance':<18} {'pairs':>7} {'matrix s':>10} {'loop s':>10} {'ratio':>7} "
          f"{'max |diff|':>11}")
    for name, areas in instances.items():
        reps = 5 if len(areas) < 50 else 1
        t_fast, g_fast = best_of(lambda a=areas: difference_matrix(a), reps)
        t_loop, g_loop = best_of(lambda a=areas: pairwise_loop(a), reps)
        err = float(np.max(np.abs(g_fast - g_loop)))
        pairs = len(areas) * (len(areas) - 1) // 2
        print(f"{name:<18} {pairs:>7} {t_fast:>10.4f} {t_loop:>10.4f} "
              f"{t_loop / t_fast:>6.1f}x {err:>11.2e}")
        key = name.split()[0]
        figures[key] = {"n": len(areas), "matrix_s": round(t_fast, 5),
                        "loop_s": round(t_loop, 5), "ratio": round(t_loop / t_fast, 2),
                        "max_abs_diff": err}
    print(json.dumps({"bench": "difference", **figures}))


if __name__ == "__main__":
    main()
