"""Benchmark: the Prefect pipeline end to end, as a user runs it.

1. `tipforge run` on the shipped catalogs with a warm PREFECT_HOME (its database exists) and
   an empty result store, so every task computes: the whole default run.
2. The same command again: every compute task comes from the cache. Ratio to (1).
3. `tipforge evaluate` of the first run's 70 (object, pair) plans on a local Dask cluster
   with 1 and with 2 single-threaded worker processes, each with an empty result store:
   the speed-up of the second worker. The default runner (2 threads) did the same plans
   inside (1); its evaluate time is printed beside them.
Targets on this 2-core machine: (1) under 180 s; (2) under 20 % of (1); 2 workers at least
1.6 × one. Final line: one JSON object with the figures.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pyarrow.parquet as pq

ROOT = Path(__file__).resolve().parents[1]
TIPFORGE = str(Path(sys.executable).parent / "tipforge")


def timed(cmd: list[str], env: dict[str, str], what: str) -> tuple[float, str]:
    print(f"{what}: {' '.join(cmd[1:])}", flush=True)
    t0 = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT)
    seconds = time.perf_counter() - t0
    if out.returncode != 0:
        sys.exit(f"{what} failed ({out.returncode}):\n{out.stdout}\n{out.stderr}")
    print(f"  {seconds:.1f} s", flush=True)
    return seconds, out.stdout


def main() -> None:
    base = {**os.environ, "PREFECT_HOME": os.environ.get("PREFECT_HOME",
                                                         str(ROOT / ".prefect"))}
    with tempfile.TemporaryDirectory(prefix="tipforge-bench-") as tmp:
        runs = Path(tmp) / "runs"
        env = {**base, "PREFECT_LOCAL_STORAGE_PATH": str(Path(tmp) / "results")}
        # warm the database (migrations) outside the measurement, as on a user's second day
        subprocess.run([sys.executable, "-c", "from prefect import flow\n"
                        "@flow\ndef warm() -> None: pass\nwarm()"],
                       env=env, check=True, capture_output=True)
        first, _ = timed([TIPFORGE, "run", "--runs-root", str(runs)], env, "first run")
        cached, _ = timed([TIPFORGE, "run", "--runs-root", str(runs)], env, "cached re-run")
        run_dirs = sorted(runs.glob("run-*"))
        manifest = json.loads((run_dirs[0] / "manifest.json").read_text())
        threads_eval = float(manifest["timings_s"]["evaluate"])
        plans = pq.read_metadata(run_dirs[0] / "plans.parquet").num_rows
        dask = {}
        for workers in (1, 2):
            wenv = {**base, "PREFECT_LOCAL_STORAGE_PATH": str(Path(tmp) / f"dask-{workers}")}
            dask[workers], _ = timed([TIPFORGE, "evaluate", str(run_dirs[0]), "--runner", "dask",
                                      "--workers", str(workers)], wenv,
                                     f"evaluate, Dask, {workers} worker(s)")
    figures = {
        "run_s": round(first, 1), "cached_rerun_s": round(cached, 1),
        "cached_ratio": round(cached / first, 3),
        "plans": plans, "evaluate_threads2_s": threads_eval,
        "evaluate_dask1_s": round(dask[1], 1), "evaluate_dask2_s": round(dask[2], 1),
        "dask_speedup": round(dask[1] / dask[2], 2),
        "targets": {"run_s": 180, "cached_ratio": 0.2, "dask_speedup": 1.6},
    }
    print(f"default run {first:.1f} s (target < 180 s); cached re-run {cached:.1f} s = "
          f"{cached / first:.1%} of it (target < 20 %)")
    print(f"evaluate {plans} plans: Dask 1 worker {dask[1]:.1f} s, 2 workers {dask[2]:.1f} s, "
          f"speed-up {dask[1] / dask[2]:.2f}× (target ≥ 1.6×); default 2 threads inside the "
          f"run: {threads_eval:.1f} s")
    print(json.dumps(figures))


if __name__ == "__main__":
    main()
