"""Benchmark: exact clustering (Russian-doll branch and bound) against Algorithm 1 (uniform-cost
search) on the same instances in the same run; the largest N the exact search proves within
60 s; the heuristic on N = 500 and its worst gap to the proven optimum.

Instance kinds: "training" (the 12 areas of the shipped training catalog), "training-like"
(areas at jittered copies of the catalog's contacts: point moved up to 3 mm along the surface,
pointing turned up to 15° about the normal), "uniform" (γ_ij ~ U(0, 2), the hardest case for
bounds). Final line: one JSON object with the figures.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.clustering import cluster
from tipforge.contact import TipShape, difference_matrix, extract_area
from tipforge.frames import rotation_about
from tipforge.sampling import sample_surface
from tipforge.shapes import build_mesh
from tipforge.training import catalog_areas, contact_on_mesh, snap_to_surface

LIMIT = 60.0


def uniform(n: int, seed: int) -> np.ndarray:
    a = np.random.default_rng(seed).random((n, n))
    g = a + a.T
    np.fill_diagonal(g, 0)
    return g


def training_like(n: int, seed: int) -> np.ndarray:
    """γ of n areas at jittered copies of the training catalog's contacts."""
    rng = np.random.default_rng(seed)
    cat = load_catalog(shipped_catalog("training"))
    tip = TipShape()
    sites = []
    for obj in cat.objects:
        mesh = build_mesh(obj)
        cloud = sample_surface(mesh, 1e6, rng)
        for grasp in obj.grasps:
            for c in grasp.contacts:
                point, normal = contact_on_mesh(mesh, c, obj.name)
                sites.append((mesh, cloud, point, normal, np.asarray(c.pointing, float),
                              c.normal is not None))
    areas = []
    while len(areas) < n:
        mesh, cloud, point, normal, pointing, fixed_normal = sites[rng.integers(len(sites))]
        offset = rng.uniform(-0.003, 0.003, 3)
        offset -= np.dot(offset, normal) * normal
        q, n_snap, _ = snap_to_surface(mesh, point + offset)
        nrm = n_snap if not fixed_normal else (q - 0 * q) / np.linalg.norm(q) if np.linalg.norm(
            q) > 0 else normal
        if fixed_normal and mesh.is_watertight and np.allclose(mesh.centroid, 0, atol=1e-3):
            nrm = q / np.linalg.norm(q)  # sphere: radial
            if abs(mesh.extents[2] - 2 * mesh.extents[0]) < 1e-3:  # cylinder along z: radial xy
                nrm = np.array([q[0], q[1], 0.0]) / np.linalg.norm(q[:2])
        t = rotation_about(nrm, rng.uniform(-np.pi / 12, np.pi / 12)) @ pointing
        areas.append(extract_area(cloud.points, cloud.normals, q, nrm, t, tip).points)
    return difference_matrix(areas)


def row(kind: str, n: int, k: int, g: np.ndarray, run_ucs: bool) -> dict:
    e = cluster(g, k, method="exact", time_limit=LIMIT)
    out = {"kind": kind, "n": n, "k": k, "exact_s": e.seconds, "exact_expanded": e.expanded,
           "exact_cost": e.cost, "exact_optimal": e.optimal}
    if run_ucs:
        u = cluster(g, k, method="ucs", time_limit=LIMIT * 5)
        out.update(ucs_s=u.seconds, ucs_expanded=u.expanded, ucs_cost=u.cost,
                   ucs_optimal=u.optimal)
    h = cluster(g, k, method="heuristic")
    out.update(heuristic_s=h.seconds, heuristic_cost=h.cost)
    return out


def show(r: dict) -> None:
    ucs = (f"{r['ucs_s']:>9.4f} {r['ucs_expanded']:>10d}" if "ucs_s" in r else
           f"{'—':>9} {'—':>10}")
    ratio = (f"{r['ucs_s'] / r['exact_s']:>7.1f}x {r['ucs_expanded'] / r['exact_expanded']:>7.1f}x"
             if "ucs_s" in r else f"{'—':>8} {'—':>8}")
    same = ("equal" if "ucs_cost" in r and abs(r["ucs_cost"] - r["exact_cost"]) <= 1e-9 * max(
        r["ucs_cost"], 1e-300) else ("—" if "ucs_cost" not in r else "DIFFER"))
    print(f"{r['kind']:<14} {r['n']:>3} {r['k']:>2} {r['exact_s']:>9.4f} "
          f"{r['exact_expanded']:>10d} {ucs} {ratio} {r['exact_cost']:>12.6g} {same:>6} "
          f"{'proven' if r['exact_optimal'] else 'budget'}", flush=True)


def main() -> None:
    print(f"{'instance':<14} {'N':>3} {'K':>2} {'exact s':>9} {'exact exp':>10} {'ucs s':>9} "
          f"{'ucs exp':>10} {'speed':>8} {'fewer':>8} {'opt cost':>12} {'costs':>6} status")
    rows = []
    training = difference_matrix([a.area for a in catalog_areas(
        load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)])
    # best of 5 for the millisecond-scale paper instance
    best = min((row("training", 12, 3, training, True) for _ in range(5)),
               key=lambda r: r["exact_s"])
    rows.append(best)
    show(best)
    for seed in range(3):
        rows.append(row("uniform", 16, 4, uniform(16, seed), True))
        show(rows[-1])
    for n, k in ((12, 3), (14, 4), (16, 4)):
        rows.append(row("training-like", n, k, training_like(n, seed=n), True))
        show(rows[-1])
    for n in (20, 30):
        rows.append(row("training-like", n, 4, training_like(n, seed=n), False))
        show(rows[-1])

    largest = {}
    for k in (3, 5):
        n, proven = 14, 0
        while True:
            r = row("uniform", n, k, uniform(n, 100 + n), False)
            rows.append(r)
            show(r)
            if not r["exact_optimal"]:
                break
            proven = n
            n += 2
        largest[k] = proven

    g500 = training_like(500, seed=500)
    t0 = time.perf_counter()
    h500 = cluster(g500, 6, method="heuristic")
    t500 = time.perf_counter() - t0
    print(f"heuristic, training-like N=500 K=6: {t500:.2f} s, cost {h500.cost:.6g}, "
          f"lower bound {h500.lower_bound:.6g} (gap {h500.gap:.1%})")
    u500 = uniform(500, 500)
    t0 = time.perf_counter()
    hu = cluster(u500, 6, method="heuristic")
    tu = time.perf_counter() - t0
    print(f"heuristic, uniform N=500 K=6: {tu:.2f} s, cost {hu.cost:.6g}, "
          f"lower bound {hu.lower_bound:.6g} (gap {hu.gap:.1%})")

    gaps = [(r["heuristic_cost"] - r["exact_cost"]) / r["exact_cost"] for r in rows
            if r["exact_optimal"] and r["exact_cost"] > 0]
    paired = [r for r in rows if "ucs_s" in r]
    u16 = [r for r in paired if r["kind"] == "uniform" and r["n"] == 16]
    figures = {
        "bench": "clustering",
        "n12_k3_training_exact_ms": round(best["exact_s"] * 1e3, 3),
        "n12_k3_training_ucs_ms": round(best["ucs_s"] * 1e3, 3),
        "n16_k4_uniform_speedup_min": round(min(r["ucs_s"] / r["exact_s"] for r in u16), 1),
        "n16_k4_uniform_fewer_expansions_min": round(
            min(r["ucs_expanded"] / r["exact_expanded"] for r in u16), 1),
        "costs_equal": all(abs(r["ucs_cost"] - r["exact_cost"]) <= 1e-9 * r["ucs_cost"]
                           for r in paired),
        "n30_k4_training_like_s": round(next(r["exact_s"] for r in rows if r["n"] == 30), 3),
        "n30_k4_training_like_proven": next(r["exact_optimal"] for r in rows if r["n"] == 30),
        "largest_n_proven_60s_uniform": {f"k{k}": v for k, v in largest.items()},
        "heuristic_n500_k6_training_like_s": round(t500, 2),
        "heuristic_n500_k6_uniform_s": round(tu, 2),
        "heuristic_worst_gap_to_optimum": max(gaps) if gaps else None,
    }
    print(json.dumps(figures))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
