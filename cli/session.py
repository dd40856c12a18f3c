"""Running a flow from a command: Prefect's settings, progress bars, Ctrl-C, the task runner,
the run directory reserved before and dropped if no flow started in it."""

from __future__ import annotations

import os
import shutil
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager, nullcontext
from functools import partial
from pathlib import Path
from typing import Any

import typer

from cli.policy import CommandExit
from tipforge.errors import TipforgeError

#: Prefect settings of every command that runs a flow; each applies only when the variable is
#: unset, so a user's own configuration wins. README "Prefect settings" explains each.
PREFECT_DEFAULTS = {
    # nothing leaves the machine
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",
    "DO_NOT_TRACK": "1",
    # the ephemeral server's start (its database is made beforehand: flows.runtime.
    # prepare_database); Prefect's default 20 s is short for a loaded 2-core machine
    "PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS": "120",
    # the console shows tipforge's progress; Prefect's INFO lines still reach the API (the UI)
    "PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL": "WARNING",
    # bad input (a TipforgeError) in one line on the console, bugs with their traceback
    "PREFECT_LOGGING_HANDLERS_CONSOLE_CLASS": "flows.logs.ConsoleHandler",
    # the task-run recorder writes events in batches every second instead of one by one every
    # 5 s, so it keeps up with hundreds of short tasks and settles quickly at exit. A whole
    # second: the recorder truncates the interval to whole seconds, and 0.5 became a flush loop
    # that never sleeps (a core's worth of the server's CPU while idle; bench/fanout.py
    # measured it at 52 % of an evaluation's CPU; test_cli.py guards it)
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE": "100",
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL": "1",
}


def prefect_environment(verbose: bool = False) -> None:
    os.environ.setdefault("PREFECT_HOME", str(Path.cwd() / ".prefect"))
    for key, value in PREFECT_DEFAULTS.items():
        os.environ.setdefault(key, value)
    if verbose:
        os.environ["PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL"] = "INFO"


@contextmanager
def progress_bars() -> Iterator[Callable[[str, int, int, str], None]]:
    """Rich progress bars, one per stage, fed by :mod:`flows.progress`."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from flows import progress

    console = Console(stderr=False, highlight=False)
    bars = Progress(TextColumn("  {task.fields[stage]:<18}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), TextColumn("{task.fields[last]}"), console=console,
                    transient=False, disable=not console.is_terminal)
    ids: dict[str, Any] = {}

    def listener(stage: str, done: int, total: int, message: str) -> None:
        if not console.is_terminal:  # logs and CI: one line per step
            typer.echo(f"  {stage} {done}/{total}" + (f": {message}" if message else ""))
            return
        if stage not in ids:
            ids[stage] = bars.add_task(stage, total=total, stage=stage, last="")
        bars.update(ids[stage], completed=done, total=total, last=message[:60])

    progress.subscribe(listener)
    try:
        with bars:
            yield listener
    finally:
        progress.unsubscribe(listener)


def stop_now(run_dir: str | None, signum: int, frame: Any) -> None:
    """Ctrl-C (SIGINT) or SIGTERM (what systemd, Kubernetes, SLURM and `timeout` send) while a
    flow runs: record the run interrupted, say so in one line and exit at once (128 + the
    signal: 130, 143). Objects still being planned are abandoned, not waited for; every
    finished one's plans are already in their part files (atomic writes), the API server stops
    with this process (flows.guard), and running the command again resumes from the cache."""
    name = signal.Signals(signum).name
    stop_run(run_dir, f"stopped by {name}", f"stopped by {name}; finished work is kept: run "
             f"the command again to resume", 128 + signum)


def stop_run(run_dir: str | None, reason: str, line: str, code: int) -> None:
    """Record the run interrupted for ``reason``, print ``line`` (and the run) as the command's
    one error line and exit with ``code`` at once, abandoning whatever still runs (its
    finished work is in atomic part files)."""
    where = ""
    if run_dir:
        try:
            from tipforge.app.runs import record_interrupted

            record_interrupted(run_dir, reason)
            where = f" ({run_dir})"
        except Exception:  # stopping matters more than the record: the next read settles it
            pass
        drop_if_unstarted(Path(run_dir))
        where = where if Path(run_dir).is_dir() else ""
    try:  # the signal may come inside a write to these very streams
        sys.stdout.flush()
    except Exception:
        pass
    os.write(2, f"tipforge: error: {line}{where}\n".encode())
    os._exit(code)


#: The signals that stop a command at once (:func:`stop_now`).
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def beside_the_main_thread(call: Callable[[], Any],
                           watch: Callable[[], str] | None = None,
                           gone: Callable[[str], None] | None = None) -> Any:
    """``call()`` in a thread of its own (in a copy of this context: Prefect's settings), the
    main thread waiting on it. Python runs signal handlers in the main thread only, and
    Prefect's flow engine, run in the main thread, puts its own SIGTERM handler in place of
    the command's: a crash report to the API, then a wait on the task runner's threads (an
    hour-long task kept the process alive after its server had gone). Beside the main thread
    the engine leaves signals alone, and SIGTERM stops the command as Ctrl-C does. Between
    waits the main thread calls ``watch()``: a non-empty answer (why the work cannot go on)
    is passed to ``gone``, which ends the command."""
    import contextvars
    import threading

    context = contextvars.copy_context()
    out: dict[str, Any] = {}

    def target() -> None:
        try:
            out["value"] = context.run(call)
        except BaseException as exc:  # re-raised in the main thread
            out["error"] = exc

    thread = threading.Thread(target=target, name="tipforge-flow", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(0.25)  # a timed wait: the main thread runs signal handlers between waits
        why = watch() if watch is not None else ""
        if why and gone is not None:
            gone(why)
    if "error" in out:
        raise out["error"]
    return out["value"]


def run_flow(flow: Any, runner: str, workers: int | None, dask_address: str | None,
              **parameters: Any) -> Any:
    """Run a flow on the chosen task runner (returning its final state) and settle the API
    before the command exits; the flow's own exception, if it raised one, is raised here.
    Ctrl-C and SIGTERM stop it at once (:func:`stop_now`), as does an API that stops
    answering (:class:`flows.runtime.ApiWatch`: exit ``API_GONE_EXIT``), and the run directory
    is held (:func:`tipforge.app.runs.held`) while it runs."""
    from flows.runners import task_runner
    from flows.runtime import API_GONE_EXIT, ApiWatch, api_server, settle
    from tipforge.app.runs import held

    run_dir = parameters.get("run_dir")
    stop = partial(stop_now, run_dir)
    before = {sig: signal.signal(sig, stop) for sig in STOP_SIGNALS}
    try:
        with (held(run_dir) if run_dir else nullcontext(), api_server(
                runner, dask_address), progress_bars()):
            run = flow.with_options(task_runner=task_runner(runner, workers, dask_address))

            def run_and_settle() -> Any:
                state = run(**parameters, return_state=True)
                settle(getattr(state.state_details, "flow_run_id", None))
                return state

            def gone(why: str) -> None:
                stop_run(run_dir, f"stopped: {why}", f"{why}; finished work is kept: start the "
                         f"server and run the command again to resume", API_GONE_EXIT)

            state = beside_the_main_thread(run_and_settle, ApiWatch(), gone)
    finally:  # a caller's own handlers back (the command line called in-process, as in tests)
        for sig, handler in before.items():
            signal.signal(sig, handler)
    result = state.result(raise_on_failure=False)
    if isinstance(result, BaseException):
        raise result
    return state


def check_runner(runner: str, workers: int | None, dask_address: str | None) -> None:
    from flows.runners import task_runner
    from flows.runtime import check_api_for_workers

    task_runner(runner, workers, dask_address)
    check_api_for_workers(runner, dask_address)


def reserve(runs_root: str) -> Path:
    from tipforge.app.runs import new_run_dir

    return new_run_dir(runs_root)


def drop_if_unstarted(run_dir: Path) -> None:
    """Remove a reserved run directory that no flow started in (nothing was recorded)."""
    if run_dir.is_dir() and not any(run_dir.iterdir()):
        shutil.rmtree(run_dir, ignore_errors=True)


def outcome(state: Any, what: str) -> None:
    if state.is_failed():
        raise CommandExit(1, f"{what} finished with failures: {state.message}")


def check_physics() -> None:
    try:
        import coacd  # noqa: F401
        import mujoco  # noqa: F401
    except ImportError as exc:
        raise TipforgeError(f"physics: needs MuJoCo and CoACD (pip install "
                            f"'tipforge[physics]'): {exc}") from None

