"""Benchmark: the recommendation's integer program on a dataset-size plans table.

A synthetic run of 300 objects × every pair of 6 designs and the flat one (22 pairs) goes
through the same path as a real run (plans and stability tables → tipforge.coverage →
tipforge.recommendation): each object has a kind of local geometry (edge, corner, curved,
flat) and a mass (log-normal about 150 g); each design suits one or two kinds, a pair's break
force is the grip's 2 μ F scaled by how well its two tips suit the object, with log-normal
noise, and one plan in ten finds no grasp. Then, for each budget, the exact answer (one HiGHS
program) and the greedy one, their seconds and coverage, and the gap. A second table is the
unstructured worst case: every (object, pair) covers independently with probability 1/4.

Target (issue: a recommendation for a catalog): the exact answer in under 5 s for the asked
budgets (M = 1, N = 2) on the 300 × 22 table. Final line: one JSON object with the figures.
"""

from __future__ import annotations

import json
import time

import numpy as np
import pandas as pd

from tipforge import coverage, recommendation
from tipforge.defaults import GRAVITY, GRIP_FORCE, LOAD_SAFETY_FACTOR, MU
from tipforge.stability import PAPER_DIRECTIONS

OBJECTS, DESIGNS = 300, ("I", "II", "III", "IV", "V", "VI")
KINDS = ("edge", "corner", "curved", "flat")
BUDGETS = ((1, None), (2, None), (3, None), (None, 1), (None, 2), (None, 3))


def synthetic_run(seed: int = 0) -> tuple[pd.DataFrame, pd.DataFrame,
                                          dict[str, coverage.ObjectLoad]]:
    """(plans, stability, loads) of the synthetic run described above."""
    rng = np.random.default_rng(seed)
    suits = {d: set(rng.choice(len(KINDS), size=rng.integers(1, 3), replace=False))
             for d in DESIGNS}
    pairs = [(a, b) for i, a in enumerate(DESIGNS) for b in DESIGNS[i:]] + [("flat", "flat")]
    plans, stab, loads = [], [], {}
    for o in range(OBJECTS):
        name, kind = f"object-{o:03d}", int(rng.integers(len(KINDS)))
        mass = float(rng.lognormal(np.log(0.15), 0.8))
        loads[name] = coverage.ObjectLoad(name, mass * GRAVITY * LOAD_SAFETY_FACTOR, mass,
                                          "catalog")
        for a, b in pairs:
            fit = np.mean([1.0 if t == "flat" and kind == 3 else
                           0.9 if t != "flat" and kind in suits[t] else 0.25 for t in (a, b)])
            ok = rng.random() > 0.1
            plans.append({"object": name, "pair": f"{a}-{b}", "tip_a": a, "tip_b": b,
                          "status": "ok" if ok else "infeasible", "feasible": ok,
                          "message": "", "collision_free": True if ok else None})
            if ok:
                stab += [{"object": name, "pair": f"{a}-{b}", "direction": d,
                          "equilibrium": True,
                          "break_force": float(2 * MU * GRIP_FORCE * fit
                                               * rng.lognormal(0.0, 0.5))}
                         for d in PAPER_DIRECTIONS]
    return pd.DataFrame(plans), pd.DataFrame(stab), loads


def timed(fn, *args, **kwargs):  # type: ignore[no-untyped-def]
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def budgets(problem: recommendation.CoverProblem, label: str) -> list[dict[str, object]]:
    print(f"\n{label}: {len(problem.objects)} objects × {len(problem.pairs)} pairs, "
          f"{int(problem.covers.sum())} covering (object, pair)")
    print(f"{'budget':<12}{'exact':>8}{'greedy':>8}{'gap':>5}{'exact s':>10}{'greedy s':>10}"
          f"{'ratio':>8}  optimal")
    rows = []
    for mounts, prints in BUDGETS:
        e, te = timed(recommendation.exact, problem, mounts, prints)
        g, tg = timed(recommendation.greedy, problem, mounts, prints)
        budget = f"M={mounts}" if mounts is not None else f"N={prints}"
        print(f"{budget:<12}{len(e.covered):>8}{len(g.covered):>8}"
              f"{len(e.covered) - len(g.covered):>5}{te:>10.2f}{tg:>10.3f}"
              f"{te / max(tg, 1e-9):>8.0f}  {e.optimal}")
        rows.append({"table": label, "budget": budget, "exact": len(e.covered),
                     "greedy": len(g.covered), "exact_s": round(te, 3),
                     "greedy_s": round(tg, 4), "optimal": e.optimal})
    return rows


def main() -> None:
    (plans, stab, loads), t_gen = timed(synthetic_run)
    frame, t_cov = timed(coverage.coverage, plans, stab, loads)
    print(f"synthetic run: {len(plans)} plans made in {t_gen:.1f} s; coverage {t_cov:.2f} s")
    structured = recommendation.problem_from_coverage(frame)
    rows = budgets(structured, "structured")
    rng = np.random.default_rng(1)
    pairs = structured.pairs
    margin = np.where(rng.random((OBJECTS, len(pairs))) < 0.25,
                      1 + rng.exponential(1.0, (OBJECTS, len(pairs))), np.nan)
    worst = recommendation.CoverProblem(structured.objects, pairs, margin)
    rows += budgets(worst, "unstructured worst case")
    asked = [r for r in rows if r["table"] == "structured" and r["budget"] in ("M=1", "N=2")]
    slowest = max(float(r["exact_s"]) for r in asked)  # type: ignore[arg-type]
    print(f"\nasked budgets (M=1, N=2) on the structured table: slowest exact answer "
          f"{slowest:.2f} s (target < 5 s): {'met' if slowest < 5 else 'MISSED'}")
    print(json.dumps({"rows": rows, "asked_slowest_s": slowest}))


if __name__ == "__main__":
    main()
