"""Benchmark: what perception costs the planner. Every mesh of ../shared/meshes (the 16 YCB
scans and CAD parts, at their catalog scales) planned from its full mesh, from a simulated
scan of 2 views and from one of 1 view (tipforge.scans defaults: 0.5 m, 60°, 640 × 480, 30°
elevation; ``--noise`` m of depth noise), with the flat pair and the designed pair of lowest
median residual on the full meshes (the shipped training catalog's K = 3 fingertips), in the
realistic default (the evaluate stage's: PIPELINE_PLANNER_ITERATIONS, Baxter's gripper, the
stability model's rest pose as the accept test) and in the paper's mode beside it.

Every plan is judged on the true mesh (tipforge.truth): its contacts where the closing fingers
meet the truth, eq. 3 there, the gripper's bodies against it. Printed per source and mode:
share of objects with a plan, share of plans collision-free on the truth (goal ≥ 95 %),
median residual on the truth and its ratio to the full-mesh plans' (goal ≤ 1.5×), seconds per
plan (goal within 2× of the mesh plan's), and what making the perceived object (scan, carving)
costs beside it.

Usage: python bench/perception.py [--noise 0.001] [--quick]   Final line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from planner import designs, shared_meshes

from tipforge.contact import rms_mm
from tipforge.defaults import PIPELINE_PLANNER_ITERATIONS
from tipforge.grasp_planning import plan
from tipforge.gripper import GripperSpec
from tipforge.perception import perceive_mesh, perceive_scan, unseen_reach
from tipforge.planner import PlannerParams
from tipforge.scans import ScanSpec, simulate_scan
from tipforge.truth import judge

SOURCES = ("mesh", "2 views", "1 view")
DESIGNED = [("I", "I"), ("I", "II"), ("I", "III"), ("II", "II"), ("II", "III"), ("III", "III")]


def perceived(mesh, source: str, noise: float):
    t0 = time.perf_counter()
    if source == "mesh":
        return perceive_mesh(mesh), 0.0
    scan = simulate_scan(mesh, ScanSpec(views=int(source[0]), noise=noise, seed=1))
    return perceive_scan(scan, mesh, unseen_reach(GripperSpec())), time.perf_counter() - t0


def one_plan(name, mesh, seen, tips, pair, mode, params, build_s) -> dict:
    a, b = tips[pair[0]], tips[pair[1]]
    r = plan(seen.solid, a, b, params, rng=0, observed=seen.observed)
    row = {"object": name, "source": seen.perception, "pair": "-".join(pair), "mode": mode,
           "feasible": r.feasible, "seconds": r.seconds, "perceive_seconds": build_s,
           "rms_mm": None, "truth_rms_mm": None, "truth_free": None, "touched": None,
           "shift_mm": None}
    if r.feasible:
        j = judge(mesh, r.best, a, b, params, rng=0)
        row.update(rms_mm=rms_mm(r.best.cost, 2), touched=j.touched,
                   truth_rms_mm=rms_mm(j.cost, 2) if np.isfinite(j.cost) else None,
                   truth_free=j.collision_free,
                   shift_mm=j.shift * 1e3 if j.touched else None)
    return row


def summary(rows: list[dict], mode: str, pair: str) -> dict[str, dict]:
    out: dict[str, dict] = {}
    base = {r["object"]: r for r in rows
            if r["mode"] == mode and r["pair"] == pair and r["source"] == "mesh"}
    for source in SOURCES:
        sel = [r for r in rows if r["mode"] == mode and r["pair"] == pair
               and r["source"] == source]
        planned = [r for r in sel if r["feasible"]]
        judged = [r for r in planned if r["mode"] == "realistic"]  # fingers met nothing: not free
        resid = [r["truth_rms_mm"] for r in planned if r["truth_rms_mm"] is not None]
        ratios = [r["truth_rms_mm"] / base[r["object"]]["truth_rms_mm"] for r in planned
                  if r["truth_rms_mm"] is not None and base[r["object"]]["feasible"]
                  and (base[r["object"]]["truth_rms_mm"] or 0) > 0]
        mesh_s = [base[r["object"]]["seconds"] for r in sel]
        out[source] = {
            "objects": len(sel), "planned": len(planned),
            "share_planned": len(planned) / len(sel) if sel else None,
            "share_free_on_truth": (sum(r["truth_free"] is True for r in judged) / len(judged)
                                    if judged else None),
            "median_truth_rms_mm": float(np.median(resid)) if resid else None,
            "median_ratio_to_mesh": float(np.median(ratios)) if ratios else None,
            "median_seconds": float(np.median([r["seconds"] for r in sel])),
            "median_mesh_seconds": float(np.median(mesh_s)),
            "median_perceive_seconds": float(np.median([r["perceive_seconds"] for r in sel])),
            "touched_share": (sum(bool(r["touched"]) for r in planned) / len(planned)
                              if planned else None),
        }
    return out


def print_summary(label: str, s: dict[str, dict]) -> None:
    print(f"\n{label}")
    print(f"  {'source':<8} {'planned':>9} {'free on truth':>14} {'median RMS':>11} "
          f"{'x mesh':>7} {'s/plan':>7} {'x mesh':>7} {'perceive s':>11}")
    for source, v in s.items():
        def f(x, fmt):
            return "-" if x is None else format(x, fmt)
        ratio_s = v["median_seconds"] / v["median_mesh_seconds"]
        free = f(v["share_free_on_truth"], ".0%")
        rms, ratio = f(v["median_truth_rms_mm"], ".3f"), f(v["median_ratio_to_mesh"], ".2f")
        print(f"  {source:<8} {v['planned']:>3}/{v['objects']:<3} {free:>14} {rms:>8} mm "
              f"{ratio:>7} {v['median_seconds']:>7.2f} {ratio_s:>7.2f} "
              f"{v['median_perceive_seconds']:>11.2f}", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", type=float, default=0.0)
    ap.add_argument("--quick", action="store_true", help="4 meshes")
    args = ap.parse_args()
    tips, _ = designs()
    meshes = shared_meshes()
    if args.quick:
        meshes = dict(list(meshes.items())[:4])
    it = PIPELINE_PLANNER_ITERATIONS
    configs = {"realistic": PlannerParams(iterations=it, gripper=GripperSpec()),
               "paper": PlannerParams.paper(iterations=it)}
    rows: list[dict] = []
    # the designed pair of lowest median residual on the full meshes (realistic default)
    full = {name: perceive_mesh(m) for name, m in meshes.items()}
    for pair in [*DESIGNED, ("flat", "flat")]:
        for name, mesh in meshes.items():
            rows.append(one_plan(name, mesh, full[name], tips, pair, "realistic",
                                 configs["realistic"], 0.0))
        print(f"full mesh, realistic, {'-'.join(pair)}: "
              f"{sum(r['feasible'] for r in rows[-len(meshes):])}/{len(meshes)} planned",
              flush=True)
    resid = {"-".join(p): np.median([r["truth_rms_mm"] for r in rows
                                     if r["pair"] == "-".join(p) and r["truth_rms_mm"]
                                     is not None] or [np.inf]) for p in DESIGNED}
    best = min(resid, key=lambda k: resid[k])
    print("designed pairs' median residual on the full meshes: "
          + ", ".join(f"{k} {v:.3f} mm" for k, v in resid.items()) + f" -> {best}", flush=True)
    pairs = [tuple(best.split("-")), ("flat", "flat")]
    rows = [r for r in rows if r["pair"] in {best, "flat-flat"}]
    for name, mesh in meshes.items():
        for source in SOURCES:
            seen, build_s = (full[name], 0.0) if source == "mesh" else perceived(
                mesh, source, args.noise)
            for mode in configs:
                for pair in pairs:
                    if source == "mesh" and mode == "realistic":
                        continue  # planned above
                    rows.append(one_plan(name, mesh, seen, tips, pair, mode, configs[mode],
                                         build_s))
        done = [r for r in rows if r["object"] == name]
        print(f"{name:<28} " + "  ".join(
            f"{r['source']}/{r['mode'][0]}/{r['pair']}: "
            + (f"{r['truth_rms_mm']:.2f}mm" if r["truth_rms_mm"] is not None else "none")
            for r in done if r["pair"] == best), flush=True)
    out = {}
    for mode in configs:
        for pair in (best, "flat-flat"):
            s = summary(rows, mode, pair)
            print_summary(f"{mode}, {pair} (noise {args.noise * 1e3:g} mm)", s)
            out[f"{mode} {pair}"] = s
    print(json.dumps({"noise": args.noise, "best_pair": best, "summary": out, "rows": rows}))


if __name__ == "__main__":
    main()
