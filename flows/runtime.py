"""Running flows from the command line: a quiet console and a clean exit.

Prefect's API server runs in a subprocess of the command (:func:`api_server`): when the command
exits it is stopped, and a guard stops it when the command is killed. Its task-run recorder
writes the events of the last task runs in a final flush, and a server stopped during that
flush logs ERROR tracebacks ("Error flushing events", CancelledError) although nothing is wrong
with the run. :func:`settle` removes the cause: it sends the client's pending events and waits
until the server has recorded every task run of the flow run as final, so the recorder has
nothing left to flush when the server stops.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from uuid import UUID

from tipforge.errors import EnvironmentFault, TipforgeError

#: Longest wait for the server to record the last task runs; past it the command exits anyway
#: (the run's own results are already stored).
SETTLE_TIMEOUT_S = 30.0
#: Polls of the task-run count that must agree before it is taken as complete.
SETTLE_STABLE_POLLS = 3
SETTLE_POLL_S = 0.25


def _flow_run_tree(client: object, root: UUID) -> list[UUID]:
    from prefect.client.schemas.filters import FlowRunFilter, FlowRunFilterParentFlowRunId

    ids, frontier = [root], [root]
    while frontier:
        children = client.read_flow_runs(  # type: ignore[attr-defined]
            flow_run_filter=FlowRunFilter(parent_flow_run_id=FlowRunFilterParentFlowRunId(
                any_=frontier)))
        frontier = [c.id for c in children if c.id not in ids]
        ids.extend(frontier)
    return ids


def settle(flow_run_id: UUID | None) -> bool:
    """Wait until the API has recorded every task run of ``flow_run_id`` and its subflows in a
    final state; True when it did within :data:`SETTLE_TIMEOUT_S`."""
    from prefect.client.orchestration import get_client
    from prefect.client.schemas.filters import TaskRunFilter, TaskRunFilterFlowRunId
    from prefect.events.worker import EventsWorker

    EventsWorker.drain_all()
    if flow_run_id is None:
        return True
    deadline = time.monotonic() + SETTLE_TIMEOUT_S
    with get_client(sync_client=True) as client:
        ids = _flow_run_tree(client, flow_run_id)
        counts: list[int] = []
        while time.monotonic() < deadline:
            runs, offset = [], 0
            while True:
                page = client.read_task_runs(
                    task_run_filter=TaskRunFilter(flow_run_id=TaskRunFilterFlowRunId(any_=ids)),
                    limit=200, offset=offset)
                runs.extend(page)
                offset += len(page)
                if len(page) < 200:
                    break
            pending = [r for r in runs if r.state is None or not r.state.is_final()]
            counts.append(len(runs))
            if not pending and len(counts) >= SETTLE_STABLE_POLLS and len(
                    set(counts[-SETTLE_STABLE_POLLS:])) == 1:
                return True
            time.sleep(SETTLE_POLL_S)
    return False



def check_api_for_workers(runner: str, dask_address: str | None) -> None:
    """An existing Dask cluster's workers cannot reach this command's ephemeral API: they need
    a Prefect server; and a server named in ``PREFECT_API_URL`` must answer as one."""
    if runner == "dask" and dask_address and not os.environ.get("PREFECT_API_URL"):
        raise TipforgeError("--dask-address needs a Prefect server the cluster's workers can "
                            "reach: start one (`make server`) and export PREFECT_API_URL on "
                            "this machine and on the workers")
    check_api_reachable()


#: Longest wait for Prefect's database to be created in a fresh PREFECT_HOME (measured here:
#: 25-45 s, the longer on a loaded machine).
DATABASE_MIGRATION_TIMEOUT_S = 900.0


def prepare_database() -> None:
    """Create and migrate the ephemeral server's database before the server starts, where the
    home has none yet: migrating is the slow part of a first start (25-45 s here), and done
    inside the server's start-up it ran out of the start-up timeout on a loaded machine. A
    database the user configured (``PREFECT_SERVER_DATABASE_CONNECTION_URL``, or its older
    name ``PREFECT_API_DATABASE_CONNECTION_URL``) is theirs."""
    import subprocess
    import sys

    if any(os.environ.get(k) for k in ("PREFECT_API_DATABASE_CONNECTION_URL",
                                       "PREFECT_SERVER_DATABASE_CONNECTION_URL")):
        return
    home = Path(os.environ.get("PREFECT_HOME") or Path.home() / ".prefect")
    if (home / "prefect.db").is_file():
        return
    print(f"  creating Prefect's database in {home} (once per PREFECT_HOME)", flush=True)
    env = {**os.environ, "PREFECT_API_URL": ""}
    try:
        done = subprocess.run([sys.executable, "-m", "prefect", "server", "database", "upgrade",
                               "-y"], env=env, capture_output=True, text=True,
                              timeout=DATABASE_MIGRATION_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise EnvironmentFault(f"Prefect's database in {home} was not created within "
                               f"{DATABASE_MIGRATION_TIMEOUT_S:.0f} s") from None
    if done.returncode != 0:
        last = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        raise EnvironmentFault(f"Prefect's database in {home} could not be created: "
                               f"{last[0][:200]}")


#: How long the named API has to answer its health check before a command starts any work.
API_HEALTH_TIMEOUT_S = 10.0
#: While a command runs, how often its API's health is checked, how long one check may take,
#: and how long the API may stay silent before the command stops (the server went away:
#: Prefect's client would otherwise retry every call, `PREFECT_CLIENT_MAX_RETRIES` times with
#: backoff, and a run kept going 4.5 min here with nothing recorded). 30 s rides out a busy
#: server on a loaded machine (its health answers within a second here even under load).
API_WATCH_EVERY_S = 5.0
API_WATCH_TIMEOUT_S = 5.0
API_GONE_AFTER_S = 30.0
#: The environment variable that sets that silence instead: longer for a server behind a slow
#: or flaky network, shorter to give up sooner. From 15 s (two missed checks and a slow one:
#: less would stop a command on one slow answer of a busy server) to a day.
API_PATIENCE_VARIABLE = "TIPFORGE_API_PATIENCE_S"
API_PATIENCE_RANGE = (2 * API_WATCH_EVERY_S + API_WATCH_TIMEOUT_S, 86_400.0)
#: The exit code of a command whose API went away (sysexits.h's EX_UNAVAILABLE).
API_GONE_EXIT = 69


def api_patience() -> float:
    """Seconds the API may stay silent while a command runs: ``TIPFORGE_API_PATIENCE_S`` if
    set (within ``API_PATIENCE_RANGE``), else ``API_GONE_AFTER_S``."""
    given = os.environ.get(API_PATIENCE_VARIABLE, "").strip()
    if not given:
        return API_GONE_AFTER_S
    low, high = API_PATIENCE_RANGE
    try:
        value = float(given)
    except ValueError:
        value = float("nan")
    if not low <= value <= high:  # NaN fails too
        raise TipforgeError(f"{API_PATIENCE_VARIABLE}: expected seconds from {low:g} to "
                            f"{high:g}, got {given!r}")
    return value


class ApiWatch:
    """The API's health while a command runs: called every ``API_WATCH_EVERY_S`` from the
    main thread, it returns "" while the API in ``PREFECT_API_URL`` answers, and why it went
    away once it has not answered for :func:`api_patience` seconds."""

    def __init__(self) -> None:
        self.patience = api_patience()
        self.url = os.environ.get("PREFECT_API_URL", "").rstrip("/")
        self.last_answer = time.monotonic()
        self.last_check = 0.0
        self.why = ""

    def __call__(self) -> str:
        now = time.monotonic()
        if not self.url or now - self.last_check < API_WATCH_EVERY_S:
            return ""
        self.last_check = now
        import httpx

        try:
            answer = httpx.get(f"{self.url}/health", timeout=API_WATCH_TIMEOUT_S)
            if answer.status_code == 200:
                self.last_answer = time.monotonic()
                return ""
            self.why = f"HTTP {answer.status_code}"
        except (httpx.HTTPError, ValueError) as exc:
            self.why = f"{type(exc).__name__}: {str(exc)[:80] or 'no answer'}"
        silent = time.monotonic() - self.last_answer
        if silent < self.patience:
            return ""
        return (f"the Prefect API at {self.url} has not answered for {silent:.0f} s "
                f"({self.why})")


def check_api_reachable() -> None:
    """The Prefect API in ``PREFECT_API_URL``, if one is set, answers its health check (GET
    ``<url>/health`` is ``true``); otherwise one line saying what is there, before any work.
    The API watch's patience is checked here too, for the same reason."""
    api_patience()
    url = os.environ.get("PREFECT_API_URL", "").rstrip("/")
    if not url:
        return
    import httpx

    try:
        answer = httpx.get(f"{url}/health", timeout=API_HEALTH_TIMEOUT_S)
        healthy = answer.status_code == 200 and answer.json() is True
        what = f"HTTP {answer.status_code}" if not healthy else ""
    except (httpx.HTTPError, httpx.InvalidURL, ValueError) as exc:
        healthy, what = False, f"{type(exc).__name__}: {str(exc)[:120] or 'no answer'}"
    if not healthy:
        raise TipforgeError(f"PREFECT_API_URL={url}: no Prefect API answers there ({what}); "
                            f"start the server (`make server`) or unset PREFECT_API_URL to use "
                            f"an ephemeral one")


@contextmanager
def api_server(runner: str, dask_address: str | None) -> Iterator[None]:
    """The Prefect API for one command: the server in ``PREFECT_API_URL`` if one is set, else
    an ephemeral server started here, guarded so it dies with the command even on SIGKILL
    (:mod:`flows.guard`), and handed to ``--runner dask``'s workers through the environment.
    Without that, every worker process would start an ephemeral API server of its own:
    measured here, three API servers on two cores took most of the CPU and a second worker
    gained 7 %."""
    import subprocess
    import sys

    check_api_for_workers(runner, dask_address)
    if os.environ.get("PREFECT_API_URL"):
        yield
        return
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL, temporary_settings

    prepare_database()
    from flows import guard as guard_module

    # the guard's own file, isolated (-I): a user's package named "flows" cannot shadow it;
    # started before the server, it finds the server itself, so a command killed while the
    # server starts (10-20 s here) leaves none behind
    guard = subprocess.Popen(
        [sys.executable, "-I", str(Path(guard_module.__file__).resolve()), str(os.getpid())],
        start_new_session=True, stdin=subprocess.DEVNULL)
    try:
        server = SubprocessASGIServer()
        import httpx

        try:
            server.start()
        except (RuntimeError, httpx.HTTPStatusError) as exc:  # "Timed out while attempting
            # to connect ...", or its health check's last error status
            raise EnvironmentFault(
                f"Prefect's ephemeral API server did not start ({str(exc)[:160]}); raise "
                f"PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS (now "
                f"{os.environ.get('PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS', '?')} s) "
                f"on a loaded machine, or start a server (`make server`)") from None
        os.environ["PREFECT_API_URL"] = server.api_url
        try:
            with temporary_settings({PREFECT_API_URL: server.api_url}):
                yield
        finally:
            del os.environ["PREFECT_API_URL"]
            server.stop()
    finally:
        guard.terminate()
        try:
            guard.wait(timeout=10)
        except subprocess.TimeoutExpired:
            guard.kill()
