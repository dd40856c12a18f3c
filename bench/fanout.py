"""Benchmark: the evaluation's fan-out, one task per (object, pair) at a base commit against one
task per object at this one, in one run, on a dataset.

    python bench/fanout.py [--base REV] [--make-run] [--objects N] [--planner paper]

1. `tipforge design` on the shipped training catalog (this commit), copied into two runs.
2. `tipforge evaluate` of each copy on the 16 meshes of ../shared/meshes (bench/shared.py) × all
   pairs: the base commit's code (a git worktree on PYTHONPATH) in one, this commit's in the
   other, each with an empty result store (every plan computed) and the same warm Prefect home.
   The process tree is sampled every 0.2 s: CPU seconds of the API server (Prefect's ephemeral
   uvicorn) and of everything else (the evaluation), summed over the processes.
3. Their tables compared (scripts/compare_runs.py): the fan-out must not change a value.
4. With --make-run, `tipforge run` (the whole default pipeline, as `make run`) at both commits,
   and their tables compared (the design stage's as well).
PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL in the environment sets the API
server's flush interval for both (the base commit's default, 0.5 s, spins its flush loop).
Goal (the architecture step): ≥ 1.3× faster, the API server's CPU under 15 % of the
evaluation's. Final line: one JSON object with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "bench"))
from compare_runs import compare  # noqa: E402
from shared import shared_meshes, write_catalog  # noqa: E402

#: The last commit whose evaluation made one task per (object, pair).
BASE = "d99ec1a"


def api_process(p: psutil.Process) -> bool:
    try:
        line = " ".join(p.cmdline())
    except psutil.Error:
        return False
    return "uvicorn" in line or "prefect.server" in line or "server start" in line


def measured(cmd: list[str], env: dict[str, str], cwd: Path, what: str) -> dict[str, float]:
    """Wall seconds of ``cmd``, and CPU seconds of its API server and of the rest of its tree."""
    print(f"{what}: {' '.join(cmd[-6:])}", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    root = psutil.Process(proc.pid)
    cpu: dict[int, tuple[bool, float]] = {}
    while proc.poll() is None:
        try:
            family = [root, *root.children(recursive=True)]
        except psutil.Error:
            family = []
        for p in family:
            try:
                t = p.cpu_times()
                cpu[p.pid] = (cpu.get(p.pid, (api_process(p), 0.0))[0],
                              t.user + t.system)  # its own: reaped children are sampled
            except psutil.Error:
                pass
        time.sleep(0.2)
    out = proc.stdout.read() if proc.stdout else ""
    seconds = time.perf_counter() - t0
    if proc.returncode not in (0, 1):  # 1: some objects failed (reported in the tables)
        sys.exit(f"{what} failed ({proc.returncode}):\n{out[-3000:]}")
    api = sum(c for is_api, c in cpu.values() if is_api)
    work = sum(c for is_api, c in cpu.values() if not is_api)
    print(f"  {seconds:.1f} s wall; CPU: evaluation {work:.1f} s, API server {api:.1f} s "
          f"({api / work:.0%} of the evaluation's)", flush=True)
    return {"wall_s": round(seconds, 1), "work_cpu_s": round(work, 1),
            "api_cpu_s": round(api, 1), "api_share": round(api / work, 3)}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--base", default=BASE)
    parser.add_argument("--make-run", action="store_true")
    parser.add_argument("--objects", type=int, default=None, help="the first N shared meshes")
    parser.add_argument("--planner", default="realistic", help="realistic (default) or paper")
    args = parser.parse_args()
    bin_dir = Path(sys.executable).parent
    home = os.environ.get("PREFECT_HOME", str(ROOT / ".prefect"))
    with tempfile.TemporaryDirectory(prefix="tipforge-fanout-") as tmp_text:
        tmp = Path(tmp_text)
        base = tmp / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(base), args.base], cwd=ROOT,
                       check=True, capture_output=True)
        try:
            env = {**os.environ, "PREFECT_HOME": home}
            old = {**env, "PYTHONPATH": f"{base / 'src'}:{base}"}
            names = [n for n, _, _ in shared_meshes()][:args.objects]
            catalog = write_catalog(tmp / "cat", names)
            new_cmd, old_cmd = [str(bin_dir / "tipforge")], [sys.executable, "-m",
                                                             "tipforge.cli"]
            subprocess.run([*new_cmd, "design", "--runs-root", str(tmp / "design")], env=env,
                           cwd=ROOT, check=True, capture_output=True)
            (designed,) = (tmp / "design").glob("run-*")
            # both commits take the recorder's flush interval from the environment when set
            # (the base commit's own default, 0.5 s, spins the API server: cli/session.py)
            flush = os.environ.get("PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL",
                                   "each commit's default")
            print(f"task-run recorder flush interval: {flush}", flush=True)
            figures: dict[str, object] = {"objects": len(names), "base": args.base,
                                          "flush_interval": flush, "planner": args.planner}
            runs = {}
            for label, cmd, cmd_env, cwd in (("before", old_cmd, old, base),
                                             ("after", new_cmd, env, ROOT)):
                run = tmp / label
                shutil.copytree(designed, run)
                for part in ("plans", "plan_points", "stability", "robustness", "coverage",
                             "recommendation"):
                    (run / f"{part}.parquet").unlink(missing_ok=True)
                shutil.rmtree(run / "parts", ignore_errors=True)
                store_env = {**cmd_env, "PREFECT_LOCAL_STORAGE_PATH": str(tmp / f"r-{label}")}
                which = args.base if label == "before" else "this commit"
                figures[label] = measured([*cmd, "evaluate", str(run), "--benchmark",
                                           str(catalog), "--planner", args.planner],
                                          store_env, cwd,
                                          f"evaluate {label} ({which})")
                runs[label] = run
            lines = compare(runs["before"], runs["after"])
            print("\n".join(f"  {line}" for line in lines))
            figures["identical"] = not [x for x in lines if x.startswith("differs")]
            b, a = figures["before"], figures["after"]
            assert isinstance(b, dict) and isinstance(a, dict)
            figures["speedup"] = round(b["wall_s"] / a["wall_s"], 2)
            print(f"evaluation of {len(names)} shared meshes × all pairs: {b['wall_s']} s → "
                  f"{a['wall_s']} s, {figures['speedup']}× (goal ≥ 1.3×); API server CPU "
                  f"{b['api_share']:.0%} → {a['api_share']:.0%} of the evaluation's (goal "
                  f"< 15 %); tables identical: {figures['identical']}")
            if args.make_run:
                for label, cmd, cmd_env, cwd in (("run_before", old_cmd, old, base),
                                                 ("run_after", new_cmd, env, ROOT)):
                    store_env = {**cmd_env,
                                 "PREFECT_LOCAL_STORAGE_PATH": str(tmp / f"r-{label}")}
                    figures[label] = measured([*cmd, "run", "--runs-root",
                                               str(tmp / label)], store_env, cwd,
                                              f"tipforge run, {label}")
                rb, ra = figures["run_before"], figures["run_after"]
                assert isinstance(rb, dict) and isinstance(ra, dict)
                (made_before,) = (tmp / "run_before").glob("run-*")
                (made_after,) = (tmp / "run_after").glob("run-*")
                lines = compare(made_before, made_after)  # the design stage's tables too
                print("\n".join(f"  {line}" for line in lines))
                figures["run_identical"] = not [x for x in lines if x.startswith("differs")]
                print(f"make run (tipforge run, defaults): {rb['wall_s']} s → {ra['wall_s']} "
                      f"s, {rb['wall_s'] / ra['wall_s']:.2f}×; API server CPU "
                      f"{rb['api_share']:.0%} → {ra['api_share']:.0%}; tables identical: "
                      f"{figures['run_identical']}")
            print(json.dumps(figures))
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(base)], cwd=ROOT,
                           capture_output=True)


if __name__ == "__main__":
    main()
