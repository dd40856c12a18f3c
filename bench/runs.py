"""Benchmark: two finished runs of the same catalogs side by side, on the figures a change to the
grasp's physics moves (the pads' frame, the choice of grasp, the gripper's kind).

``python bench/runs.py BEFORE AFTER [BEFORE2 AFTER2 ...]``: each pair of run directories is
one set (the shipped benchmark, the 16 shared meshes; the realistic default, the paper's mode),
printed as one table, before -> after:

- plans with a grasp, and plans whose note says the stability model refused grasps at rest
  (``not held at rest``: better grasps refused before one was held; ``no grasp the pads hold
  at rest``: every grasp asked refused);
- per pair: the median residual of the returned grasps (Fig 11) and of the best-fitting
  executable grasps (where a plan chose by holding), the median and mean least break force
  over the paper's four directions (Fig 13, uncapped) and over all six (what the realistic
  planner chooses by);
- designed versus flat on the same object, by the least force over six directions capped at
  the dynamometer's 30 N (and over the paper's four beside): wins, ties and losses with the
  tie band max(1 N, 10 % of the larger) (docs/design.md), and the counts at 5 % and 20 %
  beside it; by robustness, the McNemar and Wilcoxon paired tests' verdicts;
- the recommendation's answers (one pair mounted, two designs printed: objects held, pairs);
- the angle between each contact's surface normal and the closing axis (median, share over
  10°): how far the surface is from square to the pads;
- the training residual (Fig 7) and the novel/training ratio; the MuJoCo check's agreement
  (Spearman per direction, the verdict agreed, and on how many plans that chose by holding
  MuJoCo finds the chosen grasp holds at least as much as the best fit) where the run has
  one; seconds per plan.

Final line: one JSON object with every figure.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from tipforge.defaults import DYNAMOMETER_LIMIT as CAP  # forces are compared capped there
from tipforge.defaults import TIE_FORCE_REL as TIE_REL
from tipforge.defaults import forces_tie as tie  # the verdict's band

#: Bands printed beside the verdict's max(1 N, 10 %), to show how much the band decides.
TIE_REL_BESIDE = (0.05, 0.20)
PAPER = ("+X", "-X", "+Z", "-Z")
FLAT = "flat-flat"


def verdicts(least: dict[tuple[str, str], float], rel: float) -> dict[str, dict[str, int]]:
    """Per designed pair: on how many objects it holds more than flat, ties, holds less (capped
    least paper-direction forces)."""
    out: dict[str, dict[str, int]] = {}
    for (obj, pair), f in least.items():
        if pair == FLAT or (obj, FLAT) not in least:
            continue
        base = least[(obj, FLAT)]
        row = out.setdefault(pair, {"wins": 0, "ties": 0, "losses": 0})
        row["ties" if tie(f, base, rel) else "wins" if f > base else "losses"] += 1
    return out


def axis_angles(plans) -> np.ndarray:
    """Degrees between each contact's outward normal and the closing axis (outwards at it)."""
    out = []
    for r in plans.itertuples():
        c1, c2 = np.asarray(r.c1), np.asarray(r.c2)
        u = (c1 - c2) / np.linalg.norm(c1 - c2)
        for n, s in ((np.asarray(r.n1), 1.0), (np.asarray(r.n2), -1.0)):
            cos = float(np.clip(s * u @ n / np.linalg.norm(n), -1.0, 1.0))
            out.append(np.degrees(np.arccos(cos)))
    return np.asarray(out)


def figures(run_dir: Path) -> dict:
    """The figures of one finished run."""
    from reports.summary import physics_agreement
    from tipforge.app.runview import RunView

    view = RunView.load(run_dir)
    plans = view.table("plans").to_pandas()
    ok = plans[plans.feasible & (plans.status == "ok")]
    stab = view.table("stability").to_pandas()
    stab = stab[stab.object.isin(ok.object)]
    per = {}
    least_paper: dict[tuple[str, str], float] = {}
    least_all: dict[tuple[str, str], float] = {}
    for (obj, pair), g in stab.groupby(["object", "pair"]):
        f = dict(zip(g.direction, g.break_force, strict=True))
        least_paper[(obj, pair)] = min(min(f[d] for d in PAPER), CAP)
        least_all[(obj, pair)] = min(min(f.values()), CAP)
        per.setdefault(pair, {"paper": [], "all": []})
        per[pair]["paper"].append(min(f[d] for d in PAPER))
        per[pair]["all"].append(min(f.values()))
    pairs = {}
    for pair, g in ok.groupby("pair"):
        forces = per.get(pair, {"paper": [np.nan], "all": [np.nan]})
        fit = (g.best_fit_rms_mm.fillna(g.rms_mm) if "best_fit_rms_mm" in g else g.rms_mm)
        pairs[pair] = {"planned": len(g),
                       "of": int((plans.pair == pair).sum()),
                       "median_rms_mm": float(g.rms_mm.median()),
                       "median_best_fit_rms_mm": float(fit.median()),
                       "mean_all_n": float(np.mean(forces["all"])),
                       "median_paper_n": float(np.median(forces["paper"])),
                       "mean_paper_n": float(np.mean(forces["paper"])),
                       "median_all_n": float(np.median(forces["all"]))}
    notes = plans.message.fillna("")
    res = view.table("design_residuals").to_pandas()
    training = float(res[res.surface == "designed"].rms_mm.median())
    designed = ok[ok.pair != FLAT]
    novel = float(designed.rms_mm.median()) if len(designed) else float("nan")
    angles = axis_angles(ok)
    out = {"run": str(run_dir), "plans": len(plans), "planned": len(ok),
           "refused_some_at_rest": int(notes.str.contains("not held at rest").sum()),
           "refused_all_at_rest": int(notes.str.contains("no grasp the pads hold at rest").sum()),
           "pairs": pairs,
           "verdict": {f"{int(r * 100)}%": verdicts(least_all, r)
                       for r in (TIE_REL, *TIE_REL_BESIDE)},
           "verdict_paper": verdicts(least_paper, TIE_REL),
           "chose_over_best_fit": (int(ok.best_fit_c1.notna().sum())
                                   if "best_fit_c1" in ok else 0),
           "robustness": robustness_totals(view),
           "recommendation": recommendation(view),
           "axis_angle_median_deg": float(np.median(angles)) if len(angles) else None,
           "axis_angle_over_10_share": float(np.mean(angles > 10)) if len(angles) else None,
           "training_rms_mm_median": training, "novel_rms_mm_median": novel,
           "novel_over_training": novel / training,
           "seconds_per_plan_median": float(plans.seconds.median())}
    if view.has("physics_check") and view.table("physics_check").num_rows:
        phys = physics_agreement(view)
        out["physics"] = {"spearman": {d: v.get("spearman")
                                       for d, v in phys["directions"].items()},
                          "beats_flat_agree": phys["beats_flat_agree"],
                          "choice": phys["choice"]}
    return out


def robustness_totals(view) -> dict[str, list[int]]:
    """Over every designed pair: [better, worse, no significant difference, tie] by McNemar
    (success at the run's pull) and by Wilcoxon (the per-sample forces)."""
    from reports.summary import stability_wins

    out = {"mcnemar": [0, 0, 0, 0], "wilcoxon": [0, 0, 0, 0]}
    for r in stability_wins(view):
        for key, prefix in (("mcnemar", "robustness"), ("wilcoxon", "wilcoxon")):
            if f"{prefix}_wins" not in r:
                continue
            for i, k in enumerate(("wins", "losses", "no_difference", "ties")):
                out[key][i] += r[f"{prefix}_{k}"]
    return out


def recommendation(view) -> dict[str, str]:
    """The exact recommendation's answers: objects held and the pairs, per question."""
    if not view.has("recommendation"):
        return {}
    out = {}
    for r in view.table("recommendation").to_pylist():
        if r["asked"] and r["method"] == "exact":
            out[r["question"]] = (f"{r['covered']}/{r['objects']} held by "
                                  + ", ".join(f"{p} ({h})" for p, h in
                                              zip(r["pairs"], r["holds"], strict=True)))
    return out


def _v(x, fmt=".3f") -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else format(x, fmt)


def print_pair(b: dict, a: dict) -> None:
    print(f"\nbefore: {b['run']}\nafter:  {a['run']}")
    print(f"plans with a grasp: {b['planned']}/{b['plans']} -> {a['planned']}/{a['plans']}")
    print(f"plans refusing grasps at rest (some / all): {b['refused_some_at_rest']} / "
          f"{b['refused_all_at_rest']} -> {a['refused_some_at_rest']} / "
          f"{a['refused_all_at_rest']}")
    print(f"{'pair':<10} {'planned':>9} {'median RMS mm':>16} {'best-fit RMS':>16} "
          f"{'median min4 N':>15} {'mean min4 N':>13} {'median min6 N':>15} "
          f"{'mean min6 N':>13} {'min6 vs flat W/T/L':>20} {'min4 W':>8}")
    for pair in b["pairs"]:
        pb, pa = b["pairs"][pair], a["pairs"].get(pair)
        if pa is None:
            continue
        vb, va = b["verdict"]["10%"].get(pair), a["verdict"]["10%"].get(pair)
        wtl = "" if vb is None or va is None else (
            f"{vb['wins']}/{vb['ties']}/{vb['losses']} -> {va['wins']}/{va['ties']}/"
            f"{va['losses']}")
        wb4, wa4 = b["verdict_paper"].get(pair), a["verdict_paper"].get(pair)
        w4 = "" if wb4 is None or wa4 is None else f"{wb4['wins']} -> {wa4['wins']}"

        def both(key, fmt=".1f", pb=pb, pa=pa):
            return _v(pb.get(key), fmt) + " -> " + _v(pa.get(key), fmt)

        print(f"{pair:<10} {pb['planned']:>3} -> {pa['planned']:<3} "
              f"{both('median_rms_mm', '.3f'):>16} {both('median_best_fit_rms_mm', '.3f'):>16} "
              f"{both('median_paper_n'):>15} {both('mean_paper_n'):>13} "
              f"{both('median_all_n'):>15} {both('mean_all_n'):>13} {wtl:>20} {w4:>8}")
    for band in ("5%", "10%", "20%"):
        tb = [sum(v[k] for v in b["verdict"][band].values()) for k in ("wins", "ties", "losses")]
        ta = [sum(v[k] for v in a["verdict"][band].values()) for k in ("wins", "ties", "losses")]
        print(f"designed vs flat over every designed pair, band {band}: wins/ties/losses "
              f"{tb[0]}/{tb[1]}/{tb[2]} -> {ta[0]}/{ta[1]}/{ta[2]}")
    for key in ("mcnemar", "wilcoxon"):
        rb, ra = b["robustness"][key], a["robustness"][key]
        print(f"robustness by {key} over every designed pair (better/worse/no difference/tie): "
              f"{'/'.join(map(str, rb))} -> {'/'.join(map(str, ra))}")
    for q in ("mounts", "prints"):
        print(f"recommendation, {q}: {b['recommendation'].get(q, '-')} -> "
              f"{a['recommendation'].get(q, '-')}")
    print(f"plans that chose by holding over a better fit: {b['chose_over_best_fit']} -> "
          f"{a['chose_over_best_fit']}")
    for key, text in (("axis_angle_median_deg", "normal vs closing axis, median deg"),
                      ("axis_angle_over_10_share", "share of contacts over 10 deg"),
                      ("training_rms_mm_median", "training residual (Fig 7), median mm"),
                      ("novel_rms_mm_median", "novel residual (Fig 11), median mm"),
                      ("novel_over_training", "novel / training"),
                      ("seconds_per_plan_median", "seconds per plan, median")):
        ratio = (a[key] / b[key] if b[key] else None) if a[key] is not None and b[key] else None
        print(f"{text:<40} {_v(b[key], '.3f'):>8} -> {_v(a[key], '.3f'):<8} (x{_v(ratio, '.2f')})")
    for label, fig in (("before", b), ("after", a)):
        if "physics" in fig:
            rho = ", ".join(f"{d} {_v(v, '.2f')}" for d, v in fig["physics"]["spearman"].items())
            print(f"{label}: MuJoCo Spearman {rho}; designed beats flat agreed "
                  f"{fig['physics']['beats_flat_agree']}")
            choice = fig["physics"].get("choice") or {}
            if choice.get("plans"):
                print(f"{label}: MuJoCo finds the chosen grasp holds at least as much as the "
                      f"best fit on {choice['confirmed_plans']}/{choice['plans']} plans"
                      + "".join(f"\n  exception {e['object']} x {e['pair']}: MuJoCo "
                                f"{e['mujoco_chosen']:.1f} vs {e['mujoco_best_fit']:.1f} N, "
                                f"model {e['model_chosen']:.1f} vs {e['model_best_fit']:.1f} N"
                                for e in choice["exceptions"]))


def main() -> None:
    runs = [Path(p) for p in sys.argv[1:]]
    if not runs or len(runs) % 2:
        sys.exit("usage: python bench/runs.py BEFORE AFTER [BEFORE2 AFTER2 ...]")
    out = []
    for b, a in zip(runs[0::2], runs[1::2], strict=True):
        fb, fa = figures(b), figures(a)
        print_pair(fb, fa)
        out.append({"before": fb, "after": fa})
    print(json.dumps(out, default=str))


if __name__ == "__main__":
    main()
