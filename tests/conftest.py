"""Shared fixtures. The Prefect settings below keep any flow test offline and its database in
the project (the Makefile sets the same for `make run`)."""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED_MESHES = ROOT.parent / "shared" / "meshes"

os.environ.setdefault("PREFECT_HOME", str(ROOT / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
os.environ.setdefault("DO_NOT_TRACK", "1")
os.environ.setdefault("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "120")
# The suite writes the bytecode of what it imports (Python's default) even where the environment
# says not to (PYTHONDONTWRITEBYTECODE, set in many containers and CI images): the suite starts
# dozens of processes (commands, Prefect servers, Dask's workers), and each otherwise compiles
# the ~2400 modules it imports from source, about 7 s a process here. Compiling the whole venv
# at install instead (uv's --compile-bytecode) cost about 60 s more than it saved.
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
sys.dont_write_bytecode = False


#: The suite's rule on this 2-core machine: `make test` from a fresh clone under 10 minutes,
#: install included, of which pytest's part (measured here) at most SUITE_BUDGET_S; tests that
#: take longer than SLOW_TEST_S belong to the "slow" mark, so `make quick` stays quick, and a
#: test over SLOW_DOCSTRING_S says in its docstring what it proves that no cheaper test can.
SUITE_BUDGET_S = 8 * 60
SLOW_TEST_S = 10.0
SLOW_DOCSTRING_S = 20.0
#: The tests on ../shared/meshes (skipped beside a bare clone): their time is reported apart.
SHARED_MESHES_MARK = "shared_meshes"


def pytest_sessionstart(session: pytest.Session) -> None:
    import time

    session.config._tipforge_started = time.monotonic()  # type: ignore[attr-defined]


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    """Whether the test has a docstring, carried on its call report (pytest-xdist sends the
    reports, not the items, to the process that prints the summary)."""
    report = yield
    if call.when == "call":
        doc = getattr(getattr(item, "obj", None), "__doc__", None)
        report.user_properties.append(("documented", bool(doc and doc.strip())))
    return report


def _test_seconds(stats: dict[str, list[Any]]) -> dict[str, tuple[float, bool]]:
    """Each test's seconds (setup, call and teardown) and whether it uses the shared meshes."""
    out: dict[str, tuple[float, bool]] = {}
    for reports in stats.values():  # passed setups and teardowns are filed under ""
        for r in reports:
            if not hasattr(r, "duration") or not hasattr(r, "nodeid"):
                continue
            seconds, _ = out.get(r.nodeid, (0.0, False))
            out[r.nodeid] = (seconds + r.duration, SHARED_MESHES_MARK in r.keywords)
    return out


def pytest_terminal_summary(terminalreporter: Any, exitstatus: int, config: pytest.Config) -> None:
    """The suite's rule, said at its end: the ten slowest tests, the shared-mesh tests' time
    apart, any test not marked slow that took longer than SLOW_TEST_S (mark it, or make it
    quicker), and the run against its budget; over budget, the summary line (pytest's last)
    says so too."""
    import time

    stats = terminalreporter.stats
    reports = [r for key in ("passed", "failed") for r in stats.get(key, [])
               if getattr(r, "when", "") == "call"]
    unmarked = sorted((r for r in reports if r.duration > SLOW_TEST_S
                       and "slow" not in r.keywords), key=lambda r: -r.duration)
    seconds = _test_seconds(stats)
    write = terminalreporter.write_line
    write("suite: the ten slowest tests (setup, call and teardown):")
    for nodeid, (s, _) in sorted(seconds.items(), key=lambda kv: -kv[1][0])[:10]:
        write(f"  {s:6.1f} s  {nodeid}")
    shared = [s for s, on_shared in seconds.values() if on_shared]
    if shared:
        write(f"suite: {len(shared)} tests on ../shared/meshes took {sum(shared):.0f} s of test "
              f"time (over {len(seconds)} tests: {sum(s for s, _ in seconds.values()):.0f} s)")
    for r in unmarked:
        write(f"suite: {r.nodeid} took {r.duration:.0f} s and is not marked slow")
    for r in sorted(reports, key=lambda r: -r.duration):
        if r.duration > SLOW_DOCSTRING_S and not dict(r.user_properties).get("documented", True):
            write(f"suite: {r.nodeid} took {r.duration:.0f} s and has no docstring saying what "
                  f"it proves that no cheaper test can")
    start = getattr(config, "_tipforge_started", None)
    if start is not None:
        elapsed = time.monotonic() - start
        write(f"suite: {elapsed:.0f} s of its {SUITE_BUDGET_S} s budget (pytest's part of make "
              f"test)")
        if elapsed > SUITE_BUDGET_S:
            # a category of its own in the stats: pytest prints it in its last line
            stats.setdefault(f"s over the suite's {SUITE_BUDGET_S} s budget", []).extend(
                [None] * int(elapsed - SUITE_BUDGET_S))


#: The tests that share the session's pipeline run go to one test worker (``--dist loadgroup``):
#: a session fixture is built once per worker, and this one is a whole design and evaluation.
PIPELINE_GROUP = "pipeline-run"


@pytest.hookimpl(tryfirst=True)  # before pytest-xdist reads the groups
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "pipeline_run" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group(PIPELINE_GROUP))


#: The flow tests test the flows (caching, resuming, runners, servers, the command line, the
#: report), not the model: their evaluations plan in the paper's mode (Algorithm 2 alone, a
#: setting every user has: ``--planner paper``) with 4 robustness samples, not the pipeline's
#: 24. The realistic default's choice by holding, its pulls and robustness are tested at unit
#: level on small objects (tests/test_grasp_planning.py, tests/test_stability.py), and one
#: end-to-end test runs the default through the flows (tests/test_flows.py, the ephemeral API).
FLOW_ROBUSTNESS_SAMPLES = 4
FLOW_EVALUATE_ARGS = ("--planner", "paper", "--robustness-samples", str(FLOW_ROBUSTNESS_SAMPLES))
#: Their whole runs design with no basin hops (``--hops 0``: the SQP's 4 starts, 4.5 s against
#: 11 s for the default 12 hops here); the hops are tested in tests/test_fingertip.py.
FLOW_RUN_ARGS = ("--hops", "0", *FLOW_EVALUATE_ARGS)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def shared_meshes_available() -> bool:
    return (SHARED_MESHES / "catalog.csv").is_file()


def needs_shared_meshes(test: Any) -> Any:
    """A test on ../shared/meshes: skipped where they are not beside this checkout (run in CI,
    which must have them), its time reported apart."""
    skip = pytest.mark.skipif(not shared_meshes_available() and not os.environ.get("CI"),
                              reason="../shared/meshes is not beside this checkout")
    return getattr(pytest.mark, SHARED_MESHES_MARK)(skip(test))


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_http(url: str, timeout: float, proc: Any = None) -> None:
    """Wait until ``url`` answers 200 (or the process ``proc`` died)."""
    import time
    import urllib.request

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"{proc.args} exited with {proc.returncode}")
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.5)
    raise TimeoutError(f"{url} did not answer within {timeout} s")


#: A pytest-xdist worker's name ("gw0", ...), or "" without workers: each worker has Prefect
#: homes of its own (two servers migrating one SQLite database would clash).
WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
#: The test suite's own Prefect home: migrated on the first run (about 30 s on a fresh
#: machine), then reused; apart from the project's .prefect so `make run` never shares it.
TEST_PREFECT_HOME = ROOT / f".prefect-test{'-' + WORKER if WORKER else ''}"
#: The home of commands the tests run with Prefect's ephemeral API.
EPHEMERAL_PREFECT_HOME = ROOT / f".prefect-test-ephemeral{'-' + WORKER if WORKER else ''}"


#: The session server's background services that no test needs (a flow run a test starts is
#: due at once; nothing schedules, expires, cancels or automates): Prefect's full set kept one
#: idle server at 14 % of a core here, 3 % without these (the task-run recorder and the event
#: persister stay; an ephemeral API runs only its own subset, as `make run` does).
IDLE_SERVICES_OFF = {f"PREFECT_SERVER_SERVICES_{name}_ENABLED": "false" for name in (
    "SCHEDULER", "LATE_RUNS", "FOREMAN", "TRIGGERS", "PAUSE_EXPIRATIONS", "REPOSSESSOR",
    "CANCELLATION_CLEANUP")}


@pytest.fixture(scope="session")
def prefect_api(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, str]]:
    """One real Prefect server on 127.0.0.1 for the whole session (faster than an ephemeral
    server per process), a fresh result store (nothing is reused from an earlier session),
    and the environment a subprocess needs to use both. Yields that environment."""
    import subprocess

    if "prefect" in sys.modules:  # settings are read when prefect is imported
        pytest.fail("prefect was imported before the prefect_api fixture set its settings")
    port = free_port()
    env = {
        "PREFECT_HOME": str(TEST_PREFECT_HOME),
        "PREFECT_API_URL": f"http://127.0.0.1:{port}/api",
        "PREFECT_LOCAL_STORAGE_PATH": str(tmp_path_factory.mktemp("prefect-results")),
        "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
        "DO_NOT_TRACK": "1",
        "PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL": "WARNING",
        "PREFECT_LOGGING_HANDLERS_CONSOLE_CLASS": "flows.logs.ConsoleHandler",
    }
    log = open(tmp_path_factory.mktemp("prefect-server") / "server.log", "w")
    server = subprocess.Popen(
        [str(Path(sys.executable).parent / "prefect"), "server", "start", "--host",
         "127.0.0.1", "--port", str(port)],
        env={**os.environ, **env, **IDLE_SERVICES_OFF, "PREFECT_API_URL": ""}, stdout=log,
        stderr=subprocess.STDOUT)
    try:
        wait_http(f"http://127.0.0.1:{port}/api/health", 240, server)
        os.environ.update(env)
        yield {**os.environ}
    finally:
        server.terminate()
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()
        log.close()


EVIL = "<img src=x onerror=alert(1)>"

#: The benchmark of the shared pipeline run: an object whose name is markup (the report must
#: show it as text), a capsule, and a broken scan that must fail its own plans only.
SMALL_BENCHMARK = f"""
catalog: small
objects:
  - name: "{EVIL}"
    description: "an object whose name is markup: it must show as text"
    shape: {{type: prism, radius: 0.025, height: 0.06, sides: 6}}
  - name: pill
    shape: {{type: capsule, radius: 0.018, height: 0.04}}
  - name: broken-scan
    mesh: {{path: broken.stl}}
"""


@dataclass(frozen=True)
class PipelineRun:
    run_dir: Path
    runs_root: Path
    benchmark: Path
    output: str
    exit_code: int


@pytest.fixture(scope="session")
def pipeline_run(prefect_api: dict[str, str],
                 tmp_path_factory: pytest.TempPathFactory) -> PipelineRun:
    """`tipforge run` on the shipped training catalog and the small benchmark, into a run root
    given as a file:// URL, run once for the session."""
    from typer.testing import CliRunner

    from cli import app

    base = tmp_path_factory.mktemp("pipeline")
    (base / "cat").mkdir()
    (base / "cat" / "small.yaml").write_text(SMALL_BENCHMARK)
    (base / "cat" / "broken.stl").write_text("solid nothing\nendsolid nothing\n")
    runs = base / "runs"
    result = CliRunner().invoke(app, ["run", "--runs-root", runs.as_uri(), "--benchmark",
                                      str(base / "cat" / "small.yaml"), *FLOW_RUN_ARGS])
    (run,) = list(runs.glob("run-*"))
    return PipelineRun(run_dir=run, runs_root=runs, benchmark=base / "cat" / "small.yaml",
                       output=result.output, exit_code=result.exit_code)


@pytest.fixture(scope="session")
def designs(prefect_api: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`tipforge design --hops 0` on the shipped training catalog, once per test worker: the
    run directory of the tests that evaluate designs and need nothing else of a run (so they
    need not wait on the worker of the session's pipeline run)."""
    from typer.testing import CliRunner

    from cli import app

    runs = tmp_path_factory.mktemp("designs")
    result = CliRunner().invoke(app, ["design", "--runs-root", str(runs), "--hops", "0"])
    assert result.exit_code == 0, result.output
    (run,) = list(runs.glob("run-*"))
    return run

