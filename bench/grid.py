"""Benchmark: the pipeline's planner grid (``iter``, samples per range of Algorithm 2), chosen
by measurement. Three parts:

1. ``curve`` (default): quality against time over iter = 9, 12, 16, 24 on the shipped benchmark
   (every pipeline pair: the three designed fingertips of the shipped training catalog's
   K = 3 and flat) and on every mesh of ../shared/meshes at its catalog scale (the designed
   pairs I-III and III-III, and flat-flat), in the realistic default as the evaluate stage
   plans (Baxter's gripper, L = 3, the stability model's rest pose as the accept test) and in
   the paper's mode beside it. Per iter: plans with a grasp, median RMS residual of the
   designed and of the flat plans, mean seconds per plan, each as a ratio to iter 9 (the
   previous pipeline default). The knee is the smallest iter whose median designed residual
   is within KNEE_TOLERANCE of the finest grid's on both sets, in the realistic default.

2. ``--runs BEFORE AFTER``: two finished runs of the pipeline (``tipforge run --iterations
   9`` and ``--iterations 12``, same seed) side by side: per pair plans with a grasp, median
   and mean planner residual, median break force, wins over flat by break force and by
   robustness, the recommendation, the physics check's agreement where it ran, seconds per
   plan, and the residual ratio novel/training (the paper's Fig 11 against its Fig 7: median
   planner residual of the designed plans over the median residual of the training areas
   against their fingertips).

3. ``--paired A,B``: seconds per plan at iter A and at iter B timed back to back, the order
   alternating, on the shipped benchmark (III-III and flat-flat, both modes): the median of
   the per-plan ratios B / A, which a loaded machine's drift does not move as it moves the
   curve's seconds.

Usage: python bench/grid.py [--set shipped|shared|both] [--iters 9,12,16,24]
       python bench/grid.py --runs RUN_BEFORE RUN_AFTER
       python bench/grid.py --paired 9,13
Final line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from planner import SHARED, designs, shared_meshes

#: A grid is at the knee when its median designed residual is within 5 % of the finest
#: grid's: the run-to-run spread of that median over seeds on the shipped benchmark is about
#: that size (issue 13's curve: 1.43 vs 1.40 mm at iter 16 and 24).
KNEE_TOLERANCE = 0.05
CURVE = (9, 12, 16, 24)
DESIGNED = [("I", "I"), ("I", "II"), ("I", "III"), ("II", "II"), ("II", "III"), ("III", "III")]
SHARED_PAIRS = [("I", "III"), ("III", "III"), ("flat", "flat")]


def shipped_meshes() -> dict:
    from tipforge.catalog import load_catalog, shipped_catalog
    from tipforge.shapes import build_mesh

    return {o.name: build_mesh(o) for o in load_catalog(shipped_catalog("benchmark")).objects}


def one_plan(mesh, tips, pair, mode: str, iterations: int):
    from tipforge.grasp_planning import plan
    from tipforge.gripper import GripperSpec
    from tipforge.planner import PlannerParams

    a, b = tips[pair[0]], tips[pair[1]]
    if mode == "paper":
        return plan(mesh, a, b, PlannerParams.paper(iterations=iterations), rng=0)
    params = PlannerParams(iterations=iterations, gripper=GripperSpec())
    return plan(mesh, a, b, params, rng=0)


def warm_up(tips: dict) -> None:
    """One small plan per fingertip and mode before anything is timed: the compiled kernels
    and each fingertip's screening table are built once per process, as in the pipeline."""
    import trimesh

    t0 = time.perf_counter()
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    for name in tips:
        for mode in ("realistic", "paper"):
            one_plan(box, tips, (name, name), mode, 3)
    print(f"warm-up (compiled kernels, screening tables): {time.perf_counter() - t0:.1f} s",
          flush=True)


def curve(label: str, meshes: dict, tips: dict, pairs: list, iters: tuple[int, ...]
          ) -> list[dict]:
    """Every (object, pair, mode, iter) plan of one set of meshes, one row each."""
    from tipforge.contact import rms_mm

    rows = []
    for it in iters:
        for mode in ("realistic", "paper"):
            t0 = time.perf_counter()
            for name, mesh in meshes.items():
                for pair in pairs:
                    r = one_plan(mesh, tips, pair, mode, it)
                    rows.append({"set": label, "iterations": it, "mode": mode,
                                 "object": name, "pair": "-".join(pair),
                                 "feasible": bool(r.feasible), "seconds": r.seconds,
                                 "rms_mm": rms_mm(r.cost, 2) if r.feasible else None})
            done = [r for r in rows if r["iterations"] == it and r["mode"] == mode]
            print(f"{label} iter {it} {mode}: {sum(r['feasible'] for r in done)}/{len(done)} "
                  f"planned in {time.perf_counter() - t0:.0f} s", flush=True)
    return rows


def curve_summary(rows: list[dict]) -> dict:
    """Per set, mode and iter: feasible, median residuals, seconds, ratios to the first iter;
    and the knee."""
    out: dict = {}
    for label in sorted({r["set"] for r in rows}):
        for mode in ("realistic", "paper"):
            sel = [r for r in rows if r["set"] == label and r["mode"] == mode]
            iters = sorted({r["iterations"] for r in sel})
            table = {}
            for it in iters:
                at = [r for r in sel if r["iterations"] == it]
                ok = [r for r in at if r["feasible"]]
                des = [r["rms_mm"] for r in ok if r["pair"] != "flat-flat"]
                fl = [r["rms_mm"] for r in ok if r["pair"] == "flat-flat"]
                table[it] = {"plans": len(at), "feasible": len(ok),
                             "median_rms_designed_mm": float(np.median(des)) if des else None,
                             "median_rms_flat_mm": float(np.median(fl)) if fl else None,
                             "seconds_per_plan": float(np.mean([r["seconds"] for r in at]))}
            base = table[iters[0]]
            for v in table.values():
                v["rms_ratio"] = _ratio(v["median_rms_designed_mm"],
                                        base["median_rms_designed_mm"])
                v["time_ratio"] = _ratio(v["seconds_per_plan"], base["seconds_per_plan"])
            finest = table[iters[-1]]["median_rms_designed_mm"]
            knee = next((it for it in iters if finest is not None
                         and table[it]["median_rms_designed_mm"] is not None
                         and table[it]["median_rms_designed_mm"]
                         <= finest * (1 + KNEE_TOLERANCE)), None)
            out[f"{label}/{mode}"] = {"by_iter": table, "knee": knee}
    return out


def joint_knee(summary: dict) -> dict[str, int | None]:
    """Per mode, the smallest iter within KNEE_TOLERANCE of the finest grid's median designed
    residual on every set measured."""
    out: dict[str, int | None] = {}
    for mode in ("realistic", "paper"):
        sets = [v["by_iter"] for k, v in summary.items() if k.endswith("/" + mode)]
        iters = sorted({int(it) for table in sets for it in table}, key=int)
        out[mode] = next((it for it in iters if sets and all(_within(t, it) for t in sets)),
                         None)
    return out


def _within(table: dict, it: int) -> bool:
    keys = sorted(table, key=int)
    finest = table[keys[-1]]["median_rms_designed_mm"]
    at = table.get(it, table.get(str(it)))
    return (at is not None and finest is not None and at["median_rms_designed_mm"] is not None
            and at["median_rms_designed_mm"] <= finest * (1 + KNEE_TOLERANCE))


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or not b else a / b


def print_curve(summary: dict) -> None:
    for key, v in summary.items():
        print(f"\n{key} (knee: iter {v['knee']}, within {KNEE_TOLERANCE:.0%} of the finest "
              f"grid's median designed residual)")
        print(f"  {'iter':>4} {'planned':>9} {'designed mm':>12} {'x first':>8} "
              f"{'flat mm':>8} {'s/plan':>7} {'x first':>8}")
        for it, t in v["by_iter"].items():
            print(f"  {it:>4} {t['feasible']:>4}/{t['plans']:<4} {_f(t['median_rms_designed_mm'])}"
                  f"{_f(t['rms_ratio'], 9, '.2f')}{_f(t['median_rms_flat_mm'], 9)}"
                  f"{_f(t['seconds_per_plan'], 8, '.2f')}{_f(t['time_ratio'], 9, '.2f')}",
                  flush=True)


def _f(x: float | None, width: int = 13, fmt: str = ".3f") -> str:
    return f"{'-' if x is None else format(x, fmt):>{width}}"


def paired(tips: dict, a: int, b: int) -> dict:
    """Per-plan seconds at iter ``a`` and ``b``, each plan timed back to back at both, the
    order alternating; per mode the median ratio b / a."""
    rows = []
    for i, (name, mesh) in enumerate(shipped_meshes().items()):
        for pair in (("III", "III"), ("flat", "flat")):
            for mode in ("realistic", "paper"):
                order = (a, b) if i % 2 == 0 else (b, a)
                secs = {it: one_plan(mesh, tips, pair, mode, it).seconds for it in order}
                rows.append({"object": name, "pair": "-".join(pair), "mode": mode,
                             "ratio": secs[b] / secs[a], a: secs[a], b: secs[b]})
                print(f"{name:<14} {'-'.join(pair):<10} {mode:<9} iter {a}: {secs[a]:6.2f} s"
                      f"  iter {b}: {secs[b]:6.2f} s  ratio {secs[b] / secs[a]:.2f}",
                      flush=True)
    out = {}
    for mode in ("realistic", "paper"):
        sel = [r for r in rows if r["mode"] == mode]
        out[mode] = {"median_ratio": float(np.median([r["ratio"] for r in sel])),
                     f"median_s_{a}": float(np.median([r[a] for r in sel])),
                     f"median_s_{b}": float(np.median([r[b] for r in sel]))}
        print(f"{mode}: median seconds per plan {out[mode][f'median_s_{a}']:.2f} (iter {a}) "
              f"-> {out[mode][f'median_s_{b}']:.2f} (iter {b}), median per-plan ratio "
              f"{out[mode]['median_ratio']:.2f}", flush=True)
    return out


def run_figures(run_dir: Path) -> dict:
    """The figures of one finished run that a grid change can move."""
    from reports.summary import (
        evaluation_summary,
        physics_agreement,
        recommendation_lines,
        stability_wins,
    )
    from tipforge.app.runview import RunView

    view = RunView.load(run_dir)
    plans = view.table("plans").to_pandas()
    ok = plans[plans.status == "ok"]
    res = view.table("design_residuals").to_pandas()
    training = float(res[res.surface == "designed"].rms_mm.median())
    designed = ok[ok.pair != "flat-flat"]
    novel = float(designed.rms_mm.median()) if len(designed) else None
    manifest = view.manifest
    figures = {"run": str(run_dir),
               "iterations": None if manifest is None
               else manifest.parameters.get("evaluate", {}).get("planner", {}).get("iterations"),
               "stage_seconds": {} if manifest is None else {
                   s.stage: round(s.seconds, 1) for s in manifest.stages},
               "summary": evaluation_summary(view), "wins": stability_wins(view),
               "recommendation": recommendation_lines(view),
               "training_rms_mm_median": training, "novel_rms_mm_median": novel,
               "novel_over_training": _ratio(novel, training),
               "seconds_per_plan_median": float(plans.seconds.median()),
               "seconds_per_plan_mean": float(plans.seconds.mean()),
               "seconds_per_plan_sum": float(plans.seconds.sum())}
    if view.has("physics_check") and view.table("physics_check").num_rows:
        figures["physics"] = physics_agreement(view)
    return figures


def print_runs(before: dict, after: dict) -> None:
    b, a = before["summary"], after["summary"]
    print(f"before: {before['run']} (iter {before['iterations']})\n"
          f"after:  {after['run']} (iter {after['iterations']})")
    print(f"plans with a grasp: {b['feasible']}/{b['plans']} -> {a['feasible']}/{a['plans']}")
    print(f"stage seconds: {before['stage_seconds']} -> {after['stage_seconds']}")
    print(f"{'pair':<10} {'planned':>13} {'median RMS mm':>17} {'mean RMS mm':>15} "
          f"{'median break N':>16} {'wins: force':>13} {'robustness':>12}")
    wins_b = {w["pair"]: w for w in before["wins"]}
    wins_a = {w["pair"]: w for w in after["wins"]}
    after_pairs = {r["pair"]: r for r in a["pairs"]}
    for pb in b["pairs"]:  # the pairs both runs evaluated, the first run's order
        pa = after_pairs.get(pb["pair"])
        if pa is None:
            continue
        wb, wa = wins_b.get(pb["pair"]), wins_a.get(pa["pair"])
        force = (f"{wb['break_force_wins']}/{wb['objects']} -> "
                 f"{wa['break_force_wins']}/{wa['objects']}" if wb and wa else "")
        rob = f"{wb['robustness_wins']} -> {wa['robustness_wins']}" if wb and wa else ""
        print(f"{pb['pair']:<10} {pb['feasible']:>5} -> {pa['feasible']:<5} "
              f"{_pair(pb, pa, 'median_rms_mm')} {_pair(pb, pa, 'mean_rms_mm', 15)} "
              f"{_pair(pb, pa, 'median_break_force_n', 16, '.1f')} {force:>13} {rob:>12}")
    for key, text in (("training_rms_mm_median", "training residual (Fig 7), median mm"),
                      ("novel_rms_mm_median", "novel residual (Fig 11), median mm"),
                      ("novel_over_training", "novel / training"),
                      ("seconds_per_plan_median", "seconds per plan, median"),
                      ("seconds_per_plan_mean", "seconds per plan, mean")):
        print(f"{text:<40} {_f(before[key], 8)} -> {_f(after[key], 8)}  "
              f"(x{_f(_ratio(after[key], before[key]), 5, '.2f').strip()})")
    for label, fig in (("before", before), ("after", after)):
        for line in fig["recommendation"]:
            print(f"{label}: {line}")
        if "physics" in fig:
            for d, v in fig["physics"]["directions"].items():
                rho = v.get("spearman")
                print(f"{label}: physics {d}: Spearman "
                      f"{'undefined' if rho is None else format(rho, '.2f')}, median "
                      f"MuJoCo/model {_f(v['median_ratio'], 5, '.2f').strip()}")
            print(f"{label}: designed beats flat, both models agree: "
                  f"{fig['physics']['beats_flat_agree']}")


def _pair(b: dict, a: dict, key: str, width: int = 17, fmt: str = ".3f") -> str:
    def one(x):
        return "-" if x is None else format(x, fmt)
    return f"{one(b[key]) + ' -> ' + one(a[key]):>{width}}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--set", choices=("shipped", "shared", "both"), default="both")
    ap.add_argument("--iters", default=",".join(map(str, CURVE)))
    ap.add_argument("--paired", help="two iters, e.g. 9,13: per-plan seconds back to back")
    ap.add_argument("--summaries", nargs="+", type=Path, metavar="LOG",
                    help="combine the curves of earlier runs (their logs' last lines)")
    ap.add_argument("--rows", type=Path, help="write every plan's row here (JSON)")
    ap.add_argument("--runs", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = ap.parse_args()
    if args.runs:
        before, after = (run_figures(p) for p in args.runs)
        print_runs(before, after)
        print(json.dumps({"bench": "grid", "part": "runs", "before": before, "after": after},
                         default=str))
        return
    if args.summaries:
        summary = {}
        for log in args.summaries:
            last = [x for x in log.read_text().splitlines() if x.startswith("{")][-1]
            summary.update(json.loads(last)["summary"])
        print_curve(summary)
        knees = joint_knee(summary)
        print(f"knee on every set: {knees}")
        print(json.dumps({"bench": "grid", "part": "curve", "summary": summary,
                          "joint_knee": knees}))
        return
    if args.paired:
        a, b = (int(x) for x in args.paired.split(","))
        tips = designs()[0]
        warm_up(tips)
        print(json.dumps({"bench": "grid", "part": "paired", "figures": paired(tips, a, b)}))
        return
    iters = tuple(int(x) for x in args.iters.split(","))
    if args.set != "shipped" and not SHARED.is_dir():
        sys.exit(f"bench/grid.py --set {args.set} needs the shared test meshes at {SHARED}")
    tips, _ = designs()
    warm_up(tips)
    rows: list[dict] = []
    every = [*DESIGNED, ("flat", "flat")]
    if args.set in ("shipped", "both"):
        rows += curve("shipped", shipped_meshes(), tips, every, iters)
    if args.set in ("shared", "both"):
        rows += curve("shared", shared_meshes(), tips, SHARED_PAIRS, iters)
    summary = curve_summary(rows)
    print_curve(summary)
    knees = joint_knee(summary)
    print(f"knee on every set: {knees}")
    if args.rows:
        args.rows.write_text(json.dumps(rows))
    print(json.dumps({"bench": "grid", "part": "curve", "summary": summary,
                      "joint_knee": knees}))


if __name__ == "__main__":
    main()
