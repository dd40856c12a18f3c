"""The Prefect pipeline as its users run it: cached re-runs, a run killed and started again,
one bad object, a real Dask cluster, scheduled deployments on a real Prefect server."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any
from uuid import UUID

import numpy as np
import pyarrow as pa
import pytest
from typer.testing import CliRunner

from cli import app
from reports import summary
from tests.conftest import (
    EPHEMERAL_PREFECT_HOME,
    FLOW_EVALUATE_ARGS,
    FLOW_ROBUSTNESS_SAMPLES,
    FLOW_RUN_ARGS,
    ROOT,
    PipelineRun,
    free_port,
)
from tipforge.app import designing, evaluation, plan_parts, runs, store
from tipforge.app.runview import RunView
from tipforge.errors import TipforgeError
from tipforge.provenance import input_digest

pytestmark = pytest.mark.slow

TIPFORGE = str(Path(sys.executable).parent / "tipforge")
#: The smallest benchmark object: the realistic default's one end-to-end test plans on it.
ONE_OBJECT = """
catalog: one
objects:
  - name: pill
    shape: {type: capsule, radius: 0.018, height: 0.04}
"""
GOOD_BENCHMARK = """
catalog: good
objects:
  - name: hexagon
    shape: {type: prism, radius: 0.025, height: 0.06, sides: 6}
  - name: pill
    shape: {type: capsule, radius: 0.018, height: 0.04}
"""


def designed_run(designs: Path, tmp_path: Path) -> Path:
    """A new run directory holding the worker's designs (what `tipforge design` makes)."""
    run = tmp_path / "runs" / "run-designed"
    run.mkdir(parents=True)
    for name in ("fingertips.parquet", "manifest.json"):
        shutil.copy(designs / name, run / name)
    return run


def evaluating(run: Path, tmp_path: Path, env: dict[str, str]
               ) -> tuple[list[str], subprocess.Popen]:
    """`tipforge evaluate` of ``run`` on the good benchmark, two pairs (6 plans), started in a
    session of its own and returned once its first plan is in: the command and the process."""
    bench = tmp_path / "good.yaml"
    bench.write_text(GOOD_BENCHMARK)
    cmd = [TIPFORGE, "evaluate", str(run), "--benchmark", str(bench), "--pair", "I-II",
           "--pair", "II-III", "--seed", "3", *FLOW_EVALUATE_ARGS]
    process = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True, cwd=ROOT)
    deadline = time.monotonic() + 300
    while len(plan_parts.finished_plans(run)) < 1:
        assert process.poll() is None, process.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.1)
    return cmd, process


def flow_runs(flow_name: str, run_dir: Path) -> list[Any]:
    """Flow runs of ``flow_name`` on ``run_dir``, newest first."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowFilter, FlowFilterName
    from prefect.client.schemas.sorting import FlowRunSort

    with get_client(sync_client=True) as client:
        runs = client.read_flow_runs(flow_filter=FlowFilter(name=FlowFilterName(any_=[flow_name])),
                                     sort=FlowRunSort.START_TIME_DESC, limit=200)
    return [r for r in runs if str(r.parameters.get("run_dir")) == str(run_dir)]


def task_states(flow_run_id: Any, prefix: str) -> list[str]:
    """States of the flow run's task runs whose name starts with ``prefix``."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import (
        TaskRunFilter,
        TaskRunFilterFlowRunId,
        TaskRunFilterName,
    )

    with get_client(sync_client=True) as client:
        runs = client.read_task_runs(task_run_filter=TaskRunFilter(
            flow_run_id=TaskRunFilterFlowRunId(any_=[flow_run_id]),
            name=TaskRunFilterName(like_=prefix)), limit=200)  # like_ matches anywhere
    return [r.state.name for r in runs if r.state is not None and r.name.startswith(prefix)]


def check_plan_tables(run: Path, jobs: int) -> Any:
    """Every plan table passes its schema check and holds each (object, pair) exactly once."""
    tables = {t: store.check_table(t, store.read_table(run, t)) for t in store.PLAN_TABLES}
    plans = tables["plans"].to_pandas()
    assert len(plans) == jobs
    assert not plans.duplicated(["object", "pair"]).any()
    rob = tables["robustness"].to_pandas()
    assert not rob.duplicated(["object", "pair"]).any()
    assert len(rob) == int((plans.status == "ok").sum())
    return plans


# --- the pipeline run of the session ---------------------------------------------------------

def test_cached_rerun_reuses_every_finished_plan(pipeline_run: PipelineRun):
    first = pipeline_run.run_dir
    again = CliRunner().invoke(app, ["run", "--runs-root", str(pipeline_run.runs_root),
                                     "--benchmark", str(pipeline_run.benchmark),
                                     *FLOW_RUN_ARGS])
    assert again.exit_code == 1, again.output  # the broken scan still fails
    (second,) = [r for r in pipeline_run.runs_root.glob("run-*") if r != first]
    a = store.read_table(first, "plans").to_pandas().sort_values(["object", "pair"])
    b = store.read_table(second, "plans").to_pandas().sort_values(["object", "pair"])
    ok = b.status == "ok"
    assert ok.sum() == 14
    # finished plans come from the cache: computed by the first run, identical rows
    assert set(b[ok].run_id) == {first.name}
    assert set(b[~ok].run_id) == {second.name}  # failures are not cached: tried again
    cols = [c for c in a.columns if c != "run_id"]
    assert a[cols].reset_index(drop=True).equals(b[cols].reset_index(drop=True))
    for name in ("contact_areas", "differences", "elbow", "primitives", "fingertips"):
        assert store.read_table(first, name).equals(store.read_table(second, name)), name
    (evaluated,) = flow_runs("pipeline", second)[:1]
    # one task per object: the two good ones from the cache, the broken one tried again
    states = task_states(evaluated.id, "plan-")
    assert sorted(states) == ["Cached", "Cached", "Failed"], states


def test_failed_object_fails_its_own_plans_and_the_flow_says_so(pipeline_run: PipelineRun):
    run = pipeline_run.run_dir
    plans = check_plan_tables(run, 21)
    assert set(plans[plans.object == "broken-scan"].status) == {"failed"}
    assert (plans[plans.object != "broken-scan"].status == "ok").all()
    (pipeline,) = flow_runs("pipeline", run)[:1]
    assert pipeline.state.is_failed()
    assert pipeline.state.message.startswith("7 of 21 plans failed; first: object "
                                             "'broken-scan'")
    manifest = runs.read_manifest(run)
    assert manifest["status"] == "failed" and "7 of 21" in manifest["message"]
    assert set(manifest["timings_s"]) >= {"design", "evaluate", "report"}
    assert [s["stage"] for s in manifest["stages"]] == ["design", "evaluate", "recommend"]
    # the recommendation is a stage of its own: it keeps the run's outcome
    assert [s["status"] for s in manifest["stages"]] == ["completed", "failed", "completed"]


def test_artifacts_show_the_residual_summary_and_link_the_report(pipeline_run: PipelineRun):
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import (
        ArtifactFilter,
        ArtifactFilterFlowRunId,
        ArtifactFilterKey,
    )

    def artifacts(key: str, flow: str) -> list[Any]:
        (flow_run,) = flow_runs(flow, pipeline_run.run_dir)[:1]
        with get_client(sync_client=True) as client:
            return client.read_artifacts(artifact_filter=ArtifactFilter(
                key=ArtifactFilterKey(any_=[key]),
                flow_run_id=ArtifactFilterFlowRunId(any_=[flow_run.id])))

    table = artifacts("residual-summary", "pipeline")
    link = artifacts("report", "pipeline")
    wins = artifacts("stability-summary", "pipeline")
    assert len(table) == 1 and len(link) == 1 and len(wins) == 1
    win_rows = json.loads(wins[0].data) if isinstance(wins[0].data, str) else wins[0].data
    assert win_rows == summary.stability_wins(RunView.load(pipeline_run.run_dir))
    assert {r["pair"] for r in win_rows} == {"I-I", "I-II", "I-III", "II-II", "II-III",
                                             "III-III"}
    assert all(r["objects"] == 2 and 0 <= r["break_force_wins"] <= 2 for r in win_rows)
    rows = json.loads(table[0].data) if isinstance(table[0].data, str) else table[0].data
    assert {r["pair"] for r in rows} >= {"I-I", "flat-flat"}
    assert all(r["plans"] == 3 and r["failed"] == 1 for r in rows)
    assert "report.html" in str(link[0].data)


# --- resumable: a run killed with SIGKILL and started again ------------------------------------

def test_killed_evaluate_started_again_finishes_only_the_missing_plans(
        designs: Path, prefect_api: dict[str, str], tmp_path: Path):
    """`kill -9` of `tipforge evaluate` between its objects, then the same command: the parts
    saved before the kill come from Prefect's cache and only the missing objects are planned.
    Only a real process killed on a real server shows what survives a SIGKILL."""
    run = designed_run(designs, tmp_path)
    bench = tmp_path / "good.yaml"
    bench.write_text(GOOD_BENCHMARK)
    # one worker: the objects one after the other, so the kill falls between them
    cmd = [TIPFORGE, "evaluate", str(run), "--benchmark", str(bench), "--pair", "I-II",
           "--pair", "II-III", "--seed", "11", "--workers", "1", *FLOW_EVALUATE_ARGS]
    objects, jobs = 2, 2 * 3  # two objects × (I-II, II-III, flat-flat)
    log = open(tmp_path / "first.log", "w")
    first = subprocess.Popen(cmd, env=prefect_api, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True, cwd=ROOT)
    deadline = time.monotonic() + 300
    while len(plan_parts.finished_plans(run)) < 2:
        assert first.poll() is None, (tmp_path / "first.log").read_text()
        assert time.monotonic() < deadline
        time.sleep(0.1)
    os.killpg(first.pid, signal.SIGKILL)
    first.wait()
    log.close()
    done_at_kill = len(plan_parts.finished_plans(run))
    assert 2 <= done_at_kill < jobs
    assert not (run / "plans.parquet").exists()

    second = subprocess.run(cmd, env=prefect_api, capture_output=True, text=True, cwd=ROOT,
                            timeout=600)
    assert second.returncode == 0, second.stdout + second.stderr
    assert "Traceback" not in second.stdout + second.stderr
    assert "ERROR" not in second.stdout + second.stderr
    plans = check_plan_tables(run, jobs)
    assert set(plans.status) <= {"ok", "infeasible"}
    (resumed,) = flow_runs("evaluate", run)[:1]
    states = task_states(resumed.id, "plan-")
    assert len(states) == objects
    # every object finished before the kill is reused; only the missing ones are planned
    assert states.count("Cached") >= done_at_kill // (jobs // objects)
    assert states.count("Completed") == objects - states.count("Cached") > 0


# --- scale out: a real Dask scheduler and two workers -----------------------------------------

@pytest.fixture
def dask_cluster(prefect_api: dict[str, str], tmp_path: Path) -> Any:
    port = free_port()
    bin_dir = Path(sys.executable).parent
    address = f"tcp://127.0.0.1:{port}"
    logs = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=prefect_api,
                              stdout=logs, stderr=subprocess.STDOUT, cwd=ROOT)]
    from distributed import Client

    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [str(bin_dir / "dask"), "worker", address, "--nworkers", "1", "--nthreads", "1",
                 "--host", "127.0.0.1", "--no-dashboard"], env=prefect_api, stdout=logs,
                stderr=subprocess.STDOUT, cwd=ROOT))
        with Client(address, timeout=60) as client:
            client.wait_for_workers(2, timeout=120)
            yield address, client
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        logs.close()


def test_evaluate_on_a_dask_cluster(designs: Path, dask_cluster: Any,
                                    prefect_api: dict[str, str], tmp_path: Path):
    """`--runner dask` against a real scheduler and two worker processes: the plans run on the
    workers (their task counts), not in the command, and the tables are whole. Only separate
    processes show that tasks and their inputs travel to a cluster."""
    address, client = dask_cluster
    run = designed_run(designs, tmp_path)
    bench = tmp_path / "good.yaml"
    bench.write_text(GOOD_BENCHMARK)
    result = subprocess.run([TIPFORGE, "evaluate", str(run), "--benchmark", str(bench),
                             "--pair", "I-II", "--pair", "II-III", "--seed", "23",
                             "--runner", "dask", "--dask-address", address,
                             *FLOW_EVALUATE_ARGS],
                            env=prefect_api, capture_output=True, text=True, cwd=ROOT,
                            timeout=600)
    assert result.returncode == 0, result.stdout + result.stderr
    plans = check_plan_tables(run, 2 * 3)
    assert (plans.status == "ok").all() and set(plans.run_id) == {run.name}
    # the plans ran on the cluster's two workers, not in the command's process
    executed = client.run(lambda dask_worker: dask_worker.state.executed_count)
    assert len(executed) == 2 and sum(executed.values()) >= 2, executed  # a task per object


# --- scheduled runs: deployments served against a real Prefect server ------------------------

def test_serve_deployments_and_run_one_as_a_user_would(prefect_api: dict[str, str],
                                                      tmp_path: Path):
    """`tipforge serve` registers its deployments with their cron schedule on a real server,
    and `prefect deployment run` with parameter overrides is executed by the served process
    into its run root: the path of a scheduled run, which needs the server, the CLI and the
    served process together."""
    from prefect.client.orchestration import get_client

    bench = tmp_path / "good.yaml"
    bench.write_text(GOOD_BENCHMARK)
    served_root = tmp_path / "served"
    log = open(tmp_path / "serve.log", "w")
    served = subprocess.Popen([TIPFORGE, "serve", "--cron", "0 3 * * *", "--benchmark",
                               str(bench), "--runs-root", str(served_root)], env=prefect_api,
                              stdout=log, stderr=subprocess.STDOUT, cwd=ROOT,
                              start_new_session=True)
    try:
        with get_client(sync_client=True) as client:
            deadline = time.monotonic() + 120
            while True:
                assert served.poll() is None, (tmp_path / "serve.log").read_text()
                try:
                    deployment = client.read_deployment_by_name("pipeline/tipforge")
                    client.read_deployment_by_name("evaluate/tipforge")
                except Exception:
                    deployment = None
                # the deployment may exist from an earlier session: wait for this one's
                root = None if deployment is None else deployment.parameters.get("runs_root")
                if root == str(served_root):
                    break
                assert time.monotonic() < deadline, (tmp_path / "serve.log").read_text()
                time.sleep(0.5)
            assert [s.schedule.cron for s in deployment.schedules] == ["0 3 * * *"]
            started = subprocess.run(
                [str(Path(sys.executable).parent / "prefect"), "deployment", "run",
                 "pipeline/tipforge", "--params", json.dumps({"overrides": {
                     "design": {"hops": 0},
                     "evaluate": {"pairs": ["I-II"], "robustness_samples": FLOW_ROBUSTNESS_SAMPLES,
                                  "planner": "paper"}}})],
                env=prefect_api, capture_output=True, text=True, timeout=120)
            assert started.returncode == 0, started.stdout + started.stderr
            (flow_run_id,) = set(re.findall(r"UUID: ([0-9a-f-]{36})", started.stdout))
            deadline = time.monotonic() + 600
            while True:
                flow_run = client.read_flow_run(UUID(flow_run_id))
                assert flow_run.deployment_id == deployment.id
                if flow_run.state is not None and flow_run.state.is_final():
                    break
                assert time.monotonic() < deadline, (tmp_path / "serve.log").read_text()
                time.sleep(1)
            assert flow_run.state.is_completed(), (flow_run.state,
                                                   (tmp_path / "serve.log").read_text())
    finally:
        os.killpg(served.pid, signal.SIGINT)
        try:
            served.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(served.pid, signal.SIGKILL)
        log.close()
    found = list(served_root.glob("run-*"))
    assert len(found) == 1, (flow_run.parameters, (tmp_path / "serve.log").read_text())
    run = found[0]
    plans = check_plan_tables(run, 2 * 2)
    assert (plans.status == "ok").all()
    assert (run / "report.html").is_file()
    assert runs.read_manifest(run)["status"] == "completed"


# --- the wiring's own logic -------------------------------------------------------------------

def test_difference_blocks_cover_the_upper_triangle_once(rng):
    from tipforge.contact import difference_matrix, difference_pairs

    for n in (1, 2, 12, 201, 450):
        blocks = designing.difference_blocks(n, pairs_per_block=5000)
        rows = np.concatenate([np.arange(a, b) for a, b in blocks])
        assert np.array_equal(rows, np.arange(n))
    areas = [rng.normal(size=(int(rng.integers(40, 80)), 3)) * 1e-3 for _ in range(9)]
    pairs = np.stack(np.triu_indices(9, k=1), axis=1)

    g = difference_pairs(areas, pairs)
    block = pa.table({"i": pa.array(pairs[:, 0], pa.int32()),
                      "j": pa.array(pairs[:, 1], pa.int32()), "gamma": g})
    merged = store.gamma_from_table(designing.merge_difference_blocks([block], 9), 9)
    assert np.allclose(merged, difference_matrix(areas), rtol=0, atol=0)


def test_cache_keys_follow_content_not_names(tmp_path: Path):
    a, b = tmp_path / "a.stl", tmp_path / "b.stl"
    a.write_text("solid x\nendsolid x\n")
    b.write_text("solid x\nendsolid x\n")
    assert input_digest(a) == input_digest(b)  # same bytes, different names
    b.write_text("solid y\nendsolid y\n")
    assert input_digest(a) != input_digest(b)
    p = designing.DesignParams()
    assert input_digest(p) == input_digest(designing.DesignParams())
    assert input_digest(p) != input_digest(designing.DesignParams(seed=1))
    assert input_digest(np.zeros(3)) != input_digest(np.zeros(3, dtype=np.float32))
    with pytest.raises(TypeError, match="Expected inputs"):
        input_digest(object())


def test_runner_and_run_root_errors(prefect_api: dict[str, str], tmp_path: Path):
    from flows.runners import task_runner

    with pytest.raises(TipforgeError, match="expected one of threads, processes, dask, got"):
        task_runner("gpu")
    with pytest.raises(TipforgeError, match="needs --runner dask"):
        task_runner("threads", address="tcp://127.0.0.1:8786")
    assert store.resolve_root((tmp_path / "r").as_uri()) == tmp_path / "r"
    with pytest.raises(store.StoreError, match=r"s3:// file system is not supported"):
        store.resolve_root("s3://bucket/runs")
    bad = CliRunner().invoke(app, ["run", "--runs-root", "s3://bucket/runs"])
    assert bad.exit_code == 2 and "s3://" in bad.output and "Traceback" not in bad.output
    bad = CliRunner().invoke(app, ["run", "--runs-root", str(tmp_path), "--runner", "gpu"])
    assert bad.exit_code == 2 and "got 'gpu'" in bad.output and not list(tmp_path.iterdir())
    # an existing cluster's workers cannot reach this command's ephemeral API
    env = {k: v for k, v in prefect_api.items() if k != "PREFECT_API_URL"}
    bad_dask = subprocess.run([TIPFORGE, "design", "--runs-root", str(tmp_path), "--runner",
                               "dask", "--dask-address", "tcp://127.0.0.1:9"], env=env,
                              capture_output=True, text=True, timeout=120)
    assert bad_dask.returncode == 2 and not list(tmp_path.iterdir())
    assert bad_dask.stderr.strip() == ("tipforge: error: --dask-address needs a Prefect server "
                                       "the cluster's workers can reach: start one (`make "
                                       "server`) and export PREFECT_API_URL on this machine "
                                       "and on the workers")


def test_plan_task_is_the_stage(pipeline_run: PipelineRun):
    """The object's task plans each pair as one plan alone does (the mesh built once for all
    of them changes nothing), and a pair it cannot plan is that pair's outcome."""
    from tasks.evaluate import plan_object
    from tipforge.catalog import load_catalog

    obj = load_catalog(pipeline_run.benchmark).objects[1]
    params = evaluation.evaluate_params(iterations=5, robustness_samples=2, planner="paper")
    tips = store.load_designs(pipeline_run.run_dir / "fingertips.parquet")
    pairs = [("I", "II"), ("flat", "flat")]
    via_task = plan_object.fn(tips, obj, pairs, params, run_id="x")
    assert [o.pair for o in via_task] == pairs
    for outcome in via_task:
        direct = evaluation.plan_tables(tips, obj, outcome.pair, params, run_id="x")
        for name in store.PLAN_TABLES:
            timing = ["seconds"] if name == "plans" else []  # wall time differs between calls
            assert outcome.tables is not None
            assert outcome.tables[name].drop_columns(timing).equals(
                direct[name].drop_columns(timing))
    state = plan_object.fn(tips, obj, [("I", "IX"), ("flat", "flat")], params, run_id="x")
    assert state.is_failed() and "fingertip 'IX' is not in the run's designs" in state.message
    bad, good = state.data if isinstance(state.data, list) else state.result(
        raise_on_failure=False)
    assert bad.tables is None and not bad.internal and good.tables is not None


# --- the default: Prefect's ephemeral API, as `make run` uses it -----------------------------

def test_ephemeral_api_run_is_clean_and_offline(prefect_api: dict[str, str], tmp_path: Path):
    """`make run`'s path, the one end-to-end test of the realistic default (the choice by
    holding, its pulls and robustness through the flows, the cache and the report; on the
    smallest object, one pair and the fewest robustness samples): no server, the command
    starts Prefect's ephemeral API itself, in its own home (migrated once, then reused), and a
    successful run prints progress and the result only: no ERROR line, no traceback, not even
    from the server stopping at exit."""
    env = {k: v for k, v in prefect_api.items() if k != "PREFECT_API_URL"}
    env["PREFECT_HOME"] = str(EPHEMERAL_PREFECT_HOME)
    bench = tmp_path / "one.yaml"
    bench.write_text(ONE_OBJECT)
    result = subprocess.run([TIPFORGE, "run", "--runs-root", str(tmp_path / "runs"),
                             "--benchmark", str(bench), "--pair", "I-II", "--seed", "5",
                             "--hops", "0", "--robustness-samples", "2"],
                            env=env, capture_output=True, text=True, cwd=ROOT, timeout=900)
    output = result.stdout + result.stderr
    assert result.returncode == 0, output
    assert "ERROR" not in output and "Traceback" not in output and "Error" not in output
    assert output.strip().splitlines()[-1].startswith("report: ")
    (run,) = list((tmp_path / "runs").glob("run-*"))
    plans = check_plan_tables(run, 2)
    assert (plans.status == "ok").all()
    # the default's plan columns: the grasp chosen by holding beside the best-fitting one
    assert plans.holds_n.notna().all() and plans.best_fit_rms_mm.notna().all()
    manifest = runs.read_manifest(run)
    assert manifest["status"] == "completed"
    assert manifest["stages"][1]["parameters"]["planner"]["mode"] == "realistic"


@pytest.mark.parametrize(("when", "stop"), [("running", "SIGKILL"), ("starting", "SIGKILL"),
                                           ("starting", "SIGTERM")])
def test_sigkill_of_the_command_leaves_no_server_behind(prefect_api: dict[str, str],
                                                        tmp_path: Path, when: str, stop: str):
    """`kill -9` of `tipforge run` while its ephemeral API server runs: the guard stops the
    server, no process of the command survives, and the next read of the run root records the
    run as interrupted. The same while the server is still starting (was: uvicorn re-parented
    to PID 1 and running 41 s later: the guard started only once the server answered), by
    SIGKILL or SIGTERM: the guard is up before the server and finds it."""
    import psutil

    env = {k: v for k, v in prefect_api.items() if k != "PREFECT_API_URL"}
    env["PREFECT_HOME"] = str(EPHEMERAL_PREFECT_HOME)
    bench = tmp_path / "good.yaml"
    bench.write_text(GOOD_BENCHMARK)
    command = subprocess.Popen([TIPFORGE, "run", "--runs-root", str(tmp_path / "runs"),
                                "--benchmark", str(bench)], env=env, cwd=ROOT,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    parent = psutil.Process(command.pid)
    deadline, family = time.monotonic() + 300, []
    while time.monotonic() < deadline:
        family = parent.children(recursive=True)
        lines = [" ".join(p.cmdline()) for p in family if p.is_running()]
        up = any("uvicorn" in line for line in lines) and any("flows/guard.py" in line
                                                             for line in lines)
        if up and (when == "starting" or list((tmp_path / "runs").glob("run-*/manifest.json"))):
            break
        assert command.poll() is None, "the command ended before its server was up"
        time.sleep(0.05 if when == "starting" else 0.5)
    else:
        pytest.fail("the command's API server and guard never appeared")
    if when == "starting":  # the server is not answering yet
        import urllib.request

        args = next(p.cmdline() for p in family if "uvicorn" in " ".join(p.cmdline()))
        port = args[args.index("--port") + 1]
        with pytest.raises(OSError):
            urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=2)
    command.send_signal(getattr(signal, stop))
    command.wait()
    _, alive = psutil.wait_procs(family, timeout=30)
    assert not alive, [" ".join(p.cmdline()) for p in alive]
    if when == "running":
        (run,) = list((tmp_path / "runs").glob("run-*"))
        assert runs.read_manifest(run)["status"] == "interrupted"


def test_a_report_that_cannot_be_written_fails_the_run(pipeline_run: PipelineRun, tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch):
    """A full disk while the report is written: the run is not left `completed`; its
    manifest says the report failed and why, and the error goes on to the command."""
    import errno

    from prefect import flow

    import reports
    from flows.stage import report

    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    manifest = runs.read_manifest(run, settle=False)
    runs.write_manifest(run, {**manifest, "status": "completed", "message": ""})

    def full(run_dir: Path) -> Path:
        raise OSError(errno.ENOSPC, "No space left on device", str(Path(run_dir) / "report.html"))

    monkeypatch.setattr(reports, "build_report", full)

    @flow(name="report-only")
    def report_only(run_dir: Path) -> Path:
        return report(run_dir, publish=False)

    with pytest.raises(OSError, match="No space left on device"):
        report_only(run)
    after = runs.read_manifest(run)
    assert after["status"] == "failed"
    assert after["message"].startswith("report: ") and "No space left on device" in after["message"]
    assert [s["status"] for s in after["stages"]] == [s["status"] for s in manifest["stages"]]


@pytest.mark.slow
@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_ctrl_c_stops_at_once_in_one_line_and_the_run_resumes(
        designs: Path, prefect_api: dict[str, str], tmp_path: Path, stop: str):
    """SIGINT to the command's process group while it plans (what Ctrl-C in a terminal
    sends), or SIGTERM to the command alone (what `timeout`, systemd, Kubernetes and SLURM
    send; Prefect's flow engine used to take it: a crash report, then a wait on the task
    threads): it exits at once, planning nothing more, with one line, exit 128 + the signal,
    the run and its stage recorded interrupted, no process of its own left; the same command
    resumes."""
    import psutil

    run = designed_run(designs, tmp_path)
    cmd, first = evaluating(run, tmp_path, prefect_api)
    family = psutil.Process(first.pid).children(recursive=True)
    at_signal = len(plan_parts.finished_plans(run))
    number = getattr(signal, stop)
    if stop == "SIGINT":
        os.killpg(first.pid, number)
    else:
        os.kill(first.pid, number)
    t0 = time.monotonic()
    out, err = first.communicate(timeout=120)  # a hang guard; the time is printed, not judged
    print(f"{stop} to exit: {time.monotonic() - t0:.2f} s")
    # it stops instead of finishing the plans in flight and the queue: at most the part the
    # flow was writing when the signal came lands after it
    assert len(plan_parts.finished_plans(run)) <= at_signal + 1 < 2 * 3
    assert first.returncode == 128 + number, out + err
    assert "Traceback" not in out + err and "Crash detected" not in out + err
    assert "ERROR" not in out + err
    assert err.strip().splitlines()[-1].startswith(f"tipforge: error: stopped by {stop}"), err
    assert not [p for p in family if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    manifest = runs.read_manifest(run)
    assert manifest["status"] == "interrupted"
    assert manifest["stages"][-1]["status"] == "interrupted"
    again = subprocess.run(cmd, env=prefect_api, capture_output=True, text=True, cwd=ROOT,
                           timeout=600)
    assert again.returncode == 0, again.stdout + again.stderr
    check_plan_tables(run, 2 * 3)
    done = runs.read_manifest(run)
    assert done["status"] == "completed" and "running" not in [
        s["status"] for s in done["stages"]]


def test_the_evaluation_recommends_and_keeps_the_object_it_could_not_plan(
        pipeline_run: PipelineRun):
    import duckdb

    run = pipeline_run.run_dir
    cov = store.read_table(run, "coverage").to_pandas()
    plans = store.read_table(run, "plans").to_pandas()
    assert len(cov) == len(plans) == 21  # every (object, pair), the failed ones too
    broken = cov[cov.object == "broken-scan"]
    assert not broken.covered.any() and broken.reason.str.startswith("no grasp (failed").all()
    rec = duckdb.sql(f"select * from '{run / 'recommendation.parquet'}' where asked and "
                     f"method = 'exact' order by question").df()
    assert list(rec.question) == ["mounts", "prints"] and rec.optimal.all()
    assert all("broken-scan" in u for u in rec.uncovered)
    assert (rec.objects == 3).all()
    # the exact answer by brute force over the coverage table: the best single pair
    held = cov[cov.covered].groupby("pair").object.nunique()
    assert rec.covered.iloc[0] == (held.max() if len(held) else 0)
    assert "mount 1 pair:" in pipeline_run.output


def test_recommend_refuses_bad_budgets_first_and_answers_again(pipeline_run: PipelineRun,
                                                               tmp_path: Path):
    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    before = runs.read_manifest(run, settle=False)
    designs = [n for n in store.fingertip_names(run / "fingertips.parquet") if n != "flat"]
    for args, says in ((["--mounts", "0"], "expected mounts an integer ≥ 1, got 0"),
                       (["--mounts", "1000000000000"], "expected mounts at most the "),
                       (["--print", str(len(designs) + 1)], "expected prints at most the "
                                                            f"{len(designs)} designs"),
                       (["--load", "-1"], "expected the load (N) a finite number > 0"),
                       (["--load", "0"], "expected the load (N) a finite number > 0")):
        result = CliRunner().invoke(app, ["recommend", str(run), *args])
        assert result.exit_code == 2, result.output
        (line,) = result.output.strip().splitlines()
        assert says in line
    assert runs.read_manifest(run, settle=False)["stages"] == before["stages"]  # no work
    result = CliRunner().invoke(app, ["recommend", str(run), "--mounts", "2", "--load", "0.5"])
    assert result.exit_code == 0, result.output
    assert "mount 2 pairs:" in result.output and "a fixed 0.5 N" in result.output
    rec = store.read_table(run, "recommendation").to_pandas()
    asked = rec[rec.asked & (rec.question == "mounts")]
    assert set(asked.mounts) == {2} and (asked.load_rule == "a fixed 0.5 N").all()
    cov = store.read_table(run, "coverage").to_pandas()
    assert (cov.load_n == 0.5).all() and (cov.mass_source == "fixed").all()
    after = runs.read_manifest(run)
    assert after["stages"][-1]["stage"] == "recommend"
    assert after["stages"][-1]["status"] == "completed"
    assert after["status"] == before["status"]  # a recommendation changes no outcome
    assert 'id="recommendation"' in (run / "report.html").read_text()


def test_k_sweep_designs_every_k_on_the_same_areas_and_says_which_holds_most(
        prefect_api: dict[str, str], tmp_path: Path):
    """`tipforge run --k-sweep 1..2`: bad ranges refused before any work, then one run per K on
    the same training areas (the second K's from the cache), the sweep table and its page.
    The cache shared across K is a property of the flow runs, seen only through them."""
    (tmp_path / "one.yaml").write_text(ONE_OBJECT)
    runs_root = tmp_path / "runs"
    for args, says in ((["--k-sweep", "3..2"], "low ≤ high"),
                       (["--k-sweep", "1..2", "--k", "2"], "design.k (--k) cannot be set with it")):
        bad = CliRunner().invoke(app, ["run", "--runs-root", str(runs_root), *args])
        assert bad.exit_code == 2 and says in bad.output, bad.output
        assert not runs_root.exists() or not any(runs_root.iterdir())  # before any work
    result = CliRunner().invoke(app, ["run", "--runs-root", str(runs_root), "--benchmark",
                                      str(tmp_path / "one.yaml"), "--k-sweep", "1..2",
                                      *FLOW_RUN_ARGS])
    assert result.exit_code == 0, result.output
    (sweep_dir,) = runs_root.glob("sweep-*")
    table = store.read_table(sweep_dir, "sweep").to_pandas()
    assert sorted(set(table.k)) == [1, 2]
    assert list(table[table.k == 2].prints) == [0, 1, 2]
    assert (table.objects == 1).all() and (table.covered <= table.objects).all()
    assert "holds the most objects" in result.output
    assert 'id="verdict"' in (sweep_dir / "sweep.html").read_text()
    by_k = {int(r["k"]): r["run_id"] for r in table.to_dict("records")}
    one, two = (runs_root / by_k[1], runs_root / by_k[2])
    assert store.fingertip_names(one / "fingertips.parquet") == ["I", "flat"]
    assert store.fingertip_names(two / "fingertips.parquet") == ["I", "II", "flat"]
    # the same training areas and differences for every K, the second K's from the cache
    for name in ("contact_areas", "differences"):
        assert store.read_table(one, name).equals(store.read_table(two, name)), name
    (swept,) = _sweep_runs(sweep_dir)
    areas = task_states(swept.id, "contact-areas")
    objects = len(set(store.read_table(one, "contact_areas").to_pandas().object))
    assert len(areas) == 2 * objects and areas.count("Cached") >= objects
    assert set(store.read_table(two, "plans").to_pandas().pair) == {
        "I-I", "I-II", "II-II", "flat-flat"}


def _sweep_runs(sweep_dir: Path) -> list[Any]:
    """The ``k-sweep`` flow runs into ``sweep_dir``."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import FlowFilter, FlowFilterName

    with get_client(sync_client=True) as client:
        runs = client.read_flow_runs(flow_filter=FlowFilter(name=FlowFilterName(any_=["k-sweep"])),
                                     limit=50)
    return [r for r in runs if str(r.parameters.get("sweep_dir")) == str(sweep_dir)]


def test_a_second_benchmark_keeps_the_first_catalogs_rows(pipeline_run: PipelineRun,
                                                           tmp_path: Path):
    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    first = store.read_table(run, "plans").to_pandas()
    (tmp_path / "other.yaml").write_text(
        "catalog: other\nobjects:\n  - name: pill\n"
        "    shape: {type: capsule, radius: 0.02, height: 0.05}\n")
    result = CliRunner().invoke(app, ["evaluate", str(run), "--benchmark",
                                      str(tmp_path / "other.yaml"), "--pair", "I-I",
                                      *FLOW_EVALUATE_ARGS])
    assert result.exit_code == 0, result.output
    plans = store.read_table(run, "plans").to_pandas()
    kept = plans[plans.benchmark == "small"]
    cols = [c for c in first.columns if c != "benchmark"]
    assert kept[cols].reset_index(drop=True).equals(first[cols].reset_index(drop=True))
    new = plans[plans.benchmark == "other"]
    assert sorted(new.pair) == ["I-I", "flat-flat"] and set(new.object) == {"pill"}
    for table in ("stability", "robustness", "plan_points"):
        got = set(store.read_table(run, table).to_pandas().benchmark)
        assert "small" in got or table == "plan_points", table
    # the page and the summaries are of the last evaluation, and say the other is kept
    html = (run / "report.html").read_text()
    assert "evaluated on several benchmark catalogs" in html and "small (21 plans)" in html
    assert summary.evaluation_summary(RunView.load(run))["plans"] == 2


MIXED_BENCHMARK = """catalog: mixed
objects:
  - name: box
    shape: {type: box, extents: [0.04, 0.05, 0.06]}
  - name: box seen from 2 views
    shape: {type: box, extents: [0.04, 0.05, 0.06]}
    views: {count: 2}
  - name: box seen from 1 view
    shape: {type: box, extents: [0.04, 0.05, 0.06]}
    views: {count: 1}
  - name: ball scan
    cloud: {path: ball.ply, scale: 0.001}
  - name: damaged scan
    cloud: {path: damaged.ply}
"""


def test_evaluate_and_the_report_on_a_catalog_mixing_meshes_and_clouds(
        pipeline_run: PipelineRun, tmp_path: Path):
    """One benchmark of a mesh, simulated partial scans, a point-cloud file and a damaged one,
    through `tipforge evaluate`: each object perceived as its entry says, the damaged file
    fails its own plans only, the report shows perception's cost, and a bad entry is one line
    that keeps the stored rows. The catalog's formats meet the flows only here."""
    import open3d as o3d
    import trimesh

    from tipforge.sampling import sample_surface

    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    ball = sample_surface(trimesh.creation.icosphere(4, radius=25.0), 2e-2,
                          np.random.default_rng(0))  # in mm: the catalog scales it
    o3d.io.write_point_cloud(str(tmp_path / "ball.ply"), o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(ball.points)))  # no normals: estimated, outwards
    (tmp_path / "damaged.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\n"
                                           b"property float x\nproperty float y\n"
                                           b"property float z\nend_header\n0 0 0\n1 nan 1\n")
    (tmp_path / "mixed.yaml").write_text(MIXED_BENCHMARK)
    result = CliRunner().invoke(app, ["evaluate", str(run), "--benchmark",
                                      str(tmp_path / "mixed.yaml"), "--pair", "I-I",
                                      *FLOW_EVALUATE_ARGS])
    assert result.exit_code == 1, result.output  # the damaged scan's plans failed, the rest ran
    plans = store.read_table(run, "plans").to_pandas()
    plans = plans[plans.benchmark == "mixed"].set_index(["object", "pair"])
    seen = plans.perception.groupby(level=0).first().to_dict()
    assert seen == {"box": "mesh", "box seen from 2 views": "2 views",
                    "box seen from 1 view": "1 view", "ball scan": "cloud",
                    "damaged scan": "cloud"}
    two = plans.loc[("box seen from 2 views", "flat-flat")]
    assert two.status == "ok" and two.truth_touched
    # the paper's mode models no gripper: no body to check on the truth (the realistic
    # judge's gripper check: tests/test_perception.py)
    assert pd_isnull(two.truth_collision_free)
    assert two.truth_shift_mm < 1.0 and not pd_isnull(two.truth_rms_mm)
    one = plans.loc[("box seen from 1 view", "flat-flat")]
    assert one.status == "infeasible"
    assert one.message.startswith("no grasp with both contacts on observed surface")
    mesh = plans.loc[("box", "flat-flat")]
    assert mesh.truth_rms_mm == mesh.rms_mm and mesh.truth_shift_mm == 0.0
    ball_plan = plans.loc[("ball scan", "flat-flat")]
    # planned on its Poisson surface, no truth known (the paper's mode finds no candidate with
    # enough of this sparse scan's points; the realistic planner's grasp on a sampled cloud:
    # tests/test_perception.py)
    assert ball_plan.status in ("ok", "infeasible") and pd_isnull(ball_plan.truth_rms_mm)
    assert "Poisson surface" in ball_plan.message
    for pair in ("I-I", "flat-flat"):
        bad = plans.loc[("damaged scan", pair)]
        assert bad.status == "failed" and "object 'damaged scan'" in bad.message
        assert "damaged.ply" in bad.message and "\n" not in bad.message
    # the stability model scored the two-view plan on the true box
    stab = store.read_table(run, "stability").to_pandas()
    assert len(stab[(stab.object == "box seen from 2 views") & (stab.pair == "flat-flat")])
    # the report shows what perception cost, and its numbers
    html = (run / "report.html").read_text()
    assert 'id="perception"' in html and "2 views" in html and "1 view" in html
    assert list((run / "report_data").glob("perception_*.csv"))
    # a bad entry of such a catalog is one line, exit 2, and the run keeps its rows
    before = store.read_table(run, "plans")
    (tmp_path / "bad.yaml").write_text(MIXED_BENCHMARK.replace("{count: 1}", "{count: 9}"))
    result = CliRunner().invoke(app, ["evaluate", str(run), "--benchmark",
                                      str(tmp_path / "bad.yaml"), "--pair", "I-I"])
    assert result.exit_code == 2, result.output
    (line,) = result.output.strip().splitlines()
    assert "views" in line and "9" in line
    assert store.read_table(run, "plans").equals(before)


def pd_isnull(value: Any) -> bool:
    import pandas as pd

    return bool(pd.isnull(value))


def test_a_server_that_dies_mid_run_ends_the_command_in_one_line_and_the_run_resumes(
        designs: Path, prefect_api: dict[str, str], tmp_path: Path):
    """`kill -9` of the Prefect server a command works against, while it plans (was: the
    command kept retrying every call for 4.5 min and more, 258 lines of warnings): within the
    API watch's bound (30 s of silence, checked every 5 s) it records the run interrupted,
    says so in one line and exits 69 (EX_UNAVAILABLE), keeping every finished plan; with a
    server back, the same command resumes. A server of its own (the session's cannot die),
    its database copied from the session's home so it starts without migrating; the watch's
    patience is the user's setting TIPFORGE_API_PATIENCE_S at 15 s (the default's 30 s
    differs only in the number), and the line's seconds show it was used."""
    import psutil

    from flows.runtime import (
        API_GONE_AFTER_S,
        API_GONE_EXIT,
        API_PATIENCE_VARIABLE,
        API_WATCH_EVERY_S,
    )
    from tests.conftest import IDLE_SERVICES_OFF, TEST_PREFECT_HOME, wait_http

    home = tmp_path / "home"
    home.mkdir()
    shutil.copy(TEST_PREFECT_HOME / "prefect.db", home / "prefect.db")
    port = free_port()
    patience = 15.0
    env = {**prefect_api, "PREFECT_HOME": str(home),
           "PREFECT_API_URL": f"http://127.0.0.1:{port}/api", API_PATIENCE_VARIABLE: "15"}

    def start_server() -> subprocess.Popen:
        server = subprocess.Popen(
            [str(Path(sys.executable).parent / "prefect"), "server", "start", "--host",
             "127.0.0.1", "--port", str(port)], env={**env, **IDLE_SERVICES_OFF,
                                                     "PREFECT_API_URL": ""},
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        wait_http(f"http://127.0.0.1:{port}/api/health", 240, server)
        return server

    run = designed_run(designs, tmp_path)
    server = start_server()
    first = None
    try:
        cmd, first = evaluating(run, tmp_path, env)
        family = psutil.Process(first.pid).children(recursive=True)
        os.killpg(server.pid, signal.SIGKILL)
        server.wait(timeout=30)
        t0 = time.monotonic()
        out, err = first.communicate(timeout=patience + 120)
        print(f"server gone to exit: {time.monotonic() - t0:.1f} s")
    finally:
        if first is not None and first.poll() is None:
            first.kill()
    assert first.returncode == API_GONE_EXIT, out + err
    assert time.monotonic() - t0 < patience + 3 * API_WATCH_EVERY_S + 30
    line = err.strip().splitlines()[-1]
    assert line.startswith(f"tipforge: error: the Prefect API at http://127.0.0.1:{port}/api "
                           f"has not answered for "), err
    assert "finished work is kept: start the server and run the command again" in line
    silent = int(re.search(r"has not answered for (\d+) s", line).group(1))
    assert patience <= silent < API_GONE_AFTER_S, line
    assert "Traceback" not in out + err
    assert not [p for p in family if p.is_running() and p.status() != psutil.STATUS_ZOMBIE]
    manifest = runs.read_manifest(run)
    assert manifest["status"] == "interrupted" and "has not answered" in manifest["message"]
    assert len(plan_parts.finished_plans(run)) >= 1
    server = start_server()
    try:
        again = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=ROOT,
                               timeout=600)
    finally:
        os.killpg(server.pid, signal.SIGTERM)
        server.wait(timeout=60)
    assert again.returncode == 0, again.stdout + again.stderr
    check_plan_tables(run, 2 * 3)  # two objects, the two pairs and flat's
    assert runs.read_manifest(run)["status"] == "completed"
