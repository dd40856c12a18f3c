"""Benchmark: the seconds a plan takes in two source trees, paired, and whether they plan alike.

``python bench/plan_seconds.py BEFORE_TREE AFTER_TREE RUN_DIR [--planner realistic]
[--objects a,b]``: both trees plan and score every shipped benchmark object (or those named)
with every pair of RUN_DIR's fingertips
(``tipforge.app.evaluation.object_plans``: the plan, its pull test and robustness, as the
evaluate stage makes them), serially, each in a process of its own, the two processes side by
side so they share the machine's load (on 2 cores, each has one). Prints each tree's seconds
per object and per plan, the ratio, and whether every plan's ``holds_n`` and robustness
forces agree to rounding (a change that only makes the model faster must leave them as they
were).

Final line: one JSON object with every figure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

#: One tree's plans, run as ``python -c`` with the tree first on the path.
PLAN_ALL = """
import json, sys, time
from tipforge.app import evaluation as ev, store
from tipforge.catalog import load_catalog, shipped_catalog
designs = store.load_designs(sys.argv[1] + "/fingertips.parquet")
params = ev.evaluate_params(planner=sys.argv[2])
pairs = ev.default_pairs(list(designs))
names = sys.argv[4].split(",") if sys.argv[4] else None
out, t0 = [], time.perf_counter()
for obj in load_catalog(shipped_catalog("benchmark")).objects:
    if names is not None and obj.name not in names:
        continue
    t = time.perf_counter()
    for o in ev.object_plans(designs, obj, pairs, params):
        tab = o.tables or {}
        rob = tab["robustness"].to_pylist() if tab else []
        plan = tab["plans"].to_pylist()[0] if tab else {}
        out.append({"object": obj.name, "pair": "-".join(o.pair),
                    "holds_n": plan.get("holds_n"), "forces": rob[0]["forces"] if rob else None})
    print(obj.name, round(time.perf_counter() - t, 1), flush=True, file=sys.stderr)
json.dump({"seconds": time.perf_counter() - t0, "plans": out}, open(sys.argv[3], "w"))
"""


def agree(a: dict, b: dict) -> bool:
    if (a["object"], a["pair"]) != (b["object"], b["pair"]) or (a["holds_n"] is None) != (
            b["holds_n"] is None):
        return False
    if a["holds_n"] is not None and not np.isclose(a["holds_n"], b["holds_n"], rtol=1e-9):
        return False
    fa, fb = a["forces"], b["forces"]
    return (fa is None) == (fb is None) and (fa is None or np.allclose(fa, fb, rtol=1e-9,
                                                                       atol=1e-12))


def main() -> None:
    before, after, run = (str(Path(p).resolve()) for p in sys.argv[1:4])
    planner = sys.argv[sys.argv.index("--planner") + 1] if "--planner" in sys.argv else (
        "realistic")
    objects = sys.argv[sys.argv.index("--objects") + 1] if "--objects" in sys.argv else ""
    out = Path(tempfile.mkdtemp(prefix="plan-seconds-"))
    procs = {}
    for name, tree in (("before", before), ("after", after)):
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([f"{tree}/src", tree])}
        procs[name] = subprocess.Popen(
            [sys.executable, "-c", PLAN_ALL, run, planner, str(out / f"{name}.json"), objects],
            env=env,
            stderr=open(out / f"{name}.log", "w"))
    for p in procs.values():
        if p.wait() != 0:
            raise SystemExit(f"a tree failed: see {out}")
    got = {n: json.loads((out / f"{n}.json").read_text()) for n in procs}
    plans = len(got["after"]["plans"])
    same = sum(agree(a, b) for a, b in zip(got["before"]["plans"], got["after"]["plans"],
                                            strict=True))
    per = {n: g["seconds"] / max(len(g["plans"]), 1) for n, g in got.items()}
    print(f"{plans} plans ({planner}), side by side: before {got['before']['seconds']:.1f} s "
          f"({per['before']:.2f} s/plan), after {got['after']['seconds']:.1f} s "
          f"({per['after']:.2f} s/plan), after/before {per['after'] / per['before']:.3f}; "
          f"{same}/{plans} plans alike (holds_n and every robustness force)")
    print(json.dumps({"plans": plans, "planner": planner, "objects": objects or "all",
                      "same": same,
                      "before_s": got["before"]["seconds"], "after_s": got["after"]["seconds"],
                      "ratio": per["after"] / per["before"]}))


if __name__ == "__main__":
    main()
