"""Benchmark: progress and resume of a dataset-size evaluation, as a user meets them.

A catalog of 200 procedural objects (boxes, cylinders, prisms and capsules of seeded sizes,
3-8 cm) is evaluated with the flat pair on a run designed from the shipped training catalog
(`--pair flat-flat --iterations 5 --robustness-samples 1`, so the 200 plans take minutes, not
hours; the flow is the same at any size):

1. one full `tipforge evaluate`: its seconds T, and when its first "plans" progress line came
   (target: within the first 10 % of T);
2. a second evaluation of a fresh copy of the run, SIGKILLed (the process group) at 50 % of T:
   how many plans it left as part files (target: at least 40 % of 200);
3. the same command again: its plans task runs, computed against taken from the cache (every
   plan finished before the kill is reused, not planned again), and its seconds.

Each command runs against one Prefect server started for the benchmark (as `tipforge serve`
users have; the ephemeral server's start-up would count in T). Final line: one JSON object.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TIPFORGE = str(Path(sys.executable).parent / "tipforge")
OBJECTS = 200
ARGS = ["--pair", "flat-flat", "--iterations", "5", "--robustness-samples", "1"]


def catalog(path: Path, seed: int = 0) -> None:
    """The 200-object catalog."""
    rng = np.random.default_rng(seed)
    lines = ["catalog: two-hundred", "objects:"]
    for i in range(OBJECTS):
        a, b, c = (float(v) for v in rng.uniform(0.03, 0.08, 3))
        r = float(rng.uniform(0.015, 0.035))
        shape = [f"{{type: box, extents: [{a:.4f}, {b:.4f}, {c:.4f}]}}",
                 f"{{type: cylinder, radius: {r:.4f}, height: {a:.4f}, sections: 48}}",
                 f"{{type: prism, radius: {r:.4f}, height: {b:.4f}, sides: {3 + i % 4}}}",
                 f"{{type: capsule, radius: {min(r, 0.025):.4f}, height: {c:.4f}}}"][i % 4]
        lines += [f"  - name: object-{i:03d}", f"    shape: {shape}"]
    path.write_text("\n".join(lines) + "\n")


def server(env: dict[str, str], log: Path) -> subprocess.Popen[bytes]:
    import socket
    import urllib.request

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env["PREFECT_API_URL"] = f"http://127.0.0.1:{port}/api"
    proc = subprocess.Popen([str(Path(sys.executable).parent / "prefect"), "server", "start",
                             "--host", "127.0.0.1", "--port", str(port)],
                            env={**env, "PREFECT_API_URL": ""}, stdout=log.open("w"),
                            stderr=subprocess.STDOUT)
    for _ in range(600):
        try:
            urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2)
            return proc
        except OSError:
            time.sleep(1)
    raise SystemExit("the Prefect server did not start")


def evaluate(run: Path, bench: Path, env: dict[str, str], kill_at: float | None = None
             ) -> tuple[float, float | None, int]:
    """(seconds, seconds to the first plans progress line, exit code) of one evaluation,
    SIGKILLed after ``kill_at`` seconds if given."""
    t0 = time.perf_counter()
    proc = subprocess.Popen([TIPFORGE, "evaluate", str(run), "--benchmark", str(bench), *ARGS],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            cwd=ROOT, start_new_session=True, text=True)
    first: list[float] = []

    def read() -> None:  # the command's output, line by line, as it comes
        assert proc.stdout is not None
        for line in proc.stdout:
            if not first and line.startswith("  plans "):
                first.append(time.perf_counter() - t0)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    while proc.poll() is None:
        if kill_at is not None and time.perf_counter() - t0 >= kill_at:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            break
        time.sleep(0.2)
    reader.join(10)
    return time.perf_counter() - t0, (first[0] if first else None), proc.returncode


def plan_states(run: Path, env: dict[str, str]) -> dict[str, int]:
    """States of the plan task runs of the newest evaluate flow run on ``run``."""
    code = (
        "import json, sys\n"
        "from prefect.client.orchestration import get_client\n"
        "from prefect.client.schemas.filters import (FlowFilter, FlowFilterName, TaskRunFilter,"
        " TaskRunFilterFlowRunId, TaskRunFilterName)\n"
        "from prefect.client.schemas.sorting import FlowRunSort\n"
        "with get_client(sync_client=True) as c:\n"
        "    runs = [r for r in c.read_flow_runs(flow_filter=FlowFilter(name=FlowFilterName("
        "any_=['evaluate'])), sort=FlowRunSort.START_TIME_DESC, limit=20)"
        f" if r.parameters.get('run_dir') == {str(run)!r}]\n"
        "    tasks, offset = [], 0\n"
        "    while True:\n"  # the API returns at most 200 a page
        "        page = c.read_task_runs(task_run_filter=TaskRunFilter(flow_run_id="
        "TaskRunFilterFlowRunId(any_=[runs[0].id]), name=TaskRunFilterName(like_='plan-')),"
        " limit=200, offset=offset)\n"
        "        tasks += page\n"
        "        offset += 200\n"
        "        if len(page) < 200:\n"
        "            break\n"
        "    out = {}\n"
        "    for t in tasks:\n"
        "        if t.name.startswith('plan-') and t.state is not None:\n"
        "            out[t.state.name] = out.get(t.state.name, 0) + 1\n"
        "    print(json.dumps(out))\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode:
        raise SystemExit(f"reading the task runs failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    with tempfile.TemporaryDirectory(prefix="tipforge-resume-") as tmp:
        base = Path(tmp)
        env = {**os.environ, "PREFECT_HOME": str(base / "home"),
               "PREFECT_LOCAL_STORAGE_PATH": str(base / "results"),
               "PREFECT_SERVER_ANALYTICS_ENABLED": "false", "DO_NOT_TRACK": "1"}
        api = server(env, base / "server.log")
        try:
            bench = base / "two-hundred.yaml"
            catalog(bench)
            made = subprocess.run([TIPFORGE, "design", "--runs-root", str(base / "runs")],
                                  env=env, capture_output=True, text=True, cwd=ROOT)
            if made.returncode:
                raise SystemExit(f"design failed:\n{made.stdout}\n{made.stderr}")
            (designed,) = (base / "runs").glob("run-*")
            full, killed = base / "full", base / "killed"
            shutil.copytree(designed, full)
            shutil.copytree(designed, killed)
            seconds, first, rc = evaluate(full, bench, env)
            if first is None:
                raise SystemExit(f"the evaluation ({seconds:.1f} s, exit {rc}) printed no plans "
                                 f"progress line")
            print(f"full evaluation of {OBJECTS} plans: {seconds:.1f} s (exit {rc}); first "
                  f"plans progress line at {first:.1f} s = {first / seconds:.1%} of it "
                  f"(target ≤ 10 %)")
            env["PREFECT_LOCAL_STORAGE_PATH"] = str(base / "results-2")  # nothing cached yet
            at, _, _ = evaluate(killed, bench, env, kill_at=seconds / 2)
            parts = len(list((killed / "parts").glob("**/plans__*.parquet")))
            print(f"SIGKILL at {at:.1f} s (50 %): {parts} of {OBJECTS} plans in part files = "
                  f"{parts / OBJECTS:.0%} (target ≥ 40 %)")
            again, _, rc2 = evaluate(killed, bench, env)
            states = plan_states(killed, env)
            print(f"resume: {again:.1f} s (exit {rc2}) = {again / seconds:.0%} of the full "
                  f"evaluation; plan task runs {states} (every plan finished before the kill "
                  f"reused: {states.get('Cached', 0) >= parts})")
        finally:
            api.terminate()
            api.wait(30)
    print(json.dumps({"objects": OBJECTS, "full_s": round(seconds, 1),
                      "first_progress_s": round(first or -1, 1),
                      "first_progress_share": round((first or 0) / seconds, 3),
                      "killed_at_s": round(at, 1), "parts_at_kill": parts,
                      "resume_s": round(again, 1), "resume_states": states}))


if __name__ == "__main__":
    main()
