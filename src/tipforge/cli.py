"""The ``tipforge`` command line.

``import tipforge`` never loads Prefect: commands that run flows import them inside the command,
after :func:`_prefect_environment` has set Prefect's settings (offline, quiet console, database
inside the project). Whatever a run records (its manifest, its report) the flows do, so the
command line and a served deployment cannot drift; the command line checks its options before
any run directory exists, reserves the directory, runs the flow and prints what it made.

Errors: tipforge's own (:class:`tipforge.errors.TipforgeError`) are bad input, printed as one
line naming the object, the field and the value, exit 2; anything else is a bug, printed with
its traceback, exit 1. A run that finished with some failed plans exits 1 with one line.
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
import sys
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import partial
from pathlib import Path
from typing import Annotated, Any

import typer
from typer.core import TyperGroup

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.defaults import (
    BASIN_HOPS,
    DEFAULT_MOUNTS,
    DEFAULT_SEED,
    K_MAX,
    LOAD_SAFETY_FACTOR,
    OBJECT_DENSITY,
    PIPELINE_PLANNER_ITERATIONS,
    PIPELINE_ROBUSTNESS_SAMPLES,
    SAMPLING_DENSITY,
)
from tipforge.errors import EnvironmentFault, TipforgeError


class _OneLineErrors(TyperGroup):
    """Typer's command group, except that a bad option value or a usage error (click's
    ``UsageError``: a value that does not parse, an unknown option) is one line,
    ``tipforge: error: ...``, exit 2, like every other bad input (not a usage box)."""

    def main(self, *args: Any, **kwargs: Any) -> Any:
        from typer.exceptions import TyperException

        if not kwargs.get("standalone_mode", True):
            return super().main(*args, **kwargs)
        try:
            # not standalone: click's errors come here instead of into a usage box, and a
            # command's typer.Exit comes back as its code
            code = super().main(*args, **{**kwargs, "standalone_mode": False})
        except TyperException as exc:  # click's UsageError and its kin (typer vendors click)
            ctx = getattr(exc, "ctx", None)
            if type(exc).__name__ == "NoArgsIsHelpError" and ctx is not None:
                typer.echo(ctx.get_help())
            else:
                typer.echo(f"tipforge: error: {exc.format_message()}", err=True)
            sys.exit(getattr(exc, "exit_code", 2))
        except typer.Abort:
            typer.echo("tipforge: error: aborted", err=True)
            sys.exit(130)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(no_args_is_help=True, add_completion=False, cls=_OneLineErrors,
                  help="Design robot fingertips on contact primitives and plan grasps on them.")
catalog_app = typer.Typer(no_args_is_help=True, help="Catalog files: check them.")
app.add_typer(catalog_app, name="catalog")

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
    # the task-run recorder writes events in batches every half second instead of one by one
    # every 5 s, so it keeps up with hundreds of short tasks and settles quickly at exit
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE": "100",
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL": "0.5",
}

# Options shared by several commands, declared once.
Training = Annotated[Path | None, typer.Option(help="Training catalog (default: shipped)")]
Benchmark = Annotated[Path | None, typer.Option(help="Benchmark catalog (default: shipped)")]
RunsRoot = Annotated[str, typer.Option(
    help="Where run directories are created: a path or a file:// URL")]
Seed = Annotated[int, typer.Option(help="Seed of all sampling (an integer ≥ 0)")]
Density = Annotated[float, typer.Option(help="Surface samples per m²")]
FixedK = Annotated[int | None, typer.Option(help="Fix the number of primitives (default: elbow)")]
Iterations = Annotated[int, typer.Option(help="Planner samples per range (Algorithm 2)")]
Hops = Annotated[int, typer.Option(
    help="Basin hops of each fingertip's design: a count (the same seed, the same design); "
         "more are never worse and cost more (docs/benchmarks.md)")]
RobustnessSamples = Annotated[int, typer.Option(help="Perturbed grasps per plan")]
Pairs = Annotated[list[str] | None, typer.Option(
    help="A fingertip pair to evaluate, e.g. I-II (repeatable; default: every pair)")]
Planner = Annotated[str, typer.Option(
    help="Grasp planner: realistic (the gripper's bodies, limits and centre of mass) or paper "
         "(Algorithm 2 to the letter)")]
Gripper = Annotated[Path | None, typer.Option(
    help="Gripper specification (YAML; default: the benchmark catalog's, else Baxter's "
         "electric parallel gripper)")]
Runner = Annotated[str, typer.Option(help="Where tasks run: threads, processes or dask")]
Workers = Annotated[int | None, typer.Option(help="Parallel workers (default: one per core)")]
DaskAddress = Annotated[str | None, typer.Option(
    help="Scheduler of an existing Dask cluster, e.g. tcp://10.0.0.5:8786 (with --runner dask)")]
Verbose = Annotated[bool, typer.Option("--verbose", help="Show Prefect's own log lines")]


class _Exit(Exception):
    """A command's end with a code and a last line (raised inside :func:`_command`)."""

    def __init__(self, code: int, line: str) -> None:
        super().__init__(line)
        self.code, self.line = code, line


#: Errors of the machine the command runs on, said in one line (exit 1) instead of a
#: traceback: a full disk or quota, a read-only file system, no permission.
ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES,
                                errno.EPERM})


@contextmanager
def _command() -> Iterator[None]:
    """The error policy of every command: bad input in one line (exit 2), bugs with their
    traceback (exit 1)."""
    try:
        yield
    except _Exit as done:
        typer.echo(f"tipforge: error: {done.line}", err=True)
        raise typer.Exit(code=done.code) from None
    except TipforgeError as exc:
        typer.echo(f"tipforge: error: {exc}", err=True)
        raise typer.Exit(code=2) from None
    except typer.Exit:
        raise
    except EnvironmentFault as exc:
        typer.echo(f"tipforge: error: {exc}", err=True)
        raise typer.Exit(code=1) from None
    except OSError as exc:
        if exc.errno not in ENVIRONMENT_ERRNOS:
            typer.echo(traceback.format_exc(), err=True, nl=False)
            raise typer.Exit(code=1) from None
        # not a bug and not bad input: the machine's own state (a full disk, a read-only or
        # forbidden place); files already stored are intact (every write is atomic) and the
        # next command finds the run interrupted
        verb = " writing" if exc.errno in (errno.ENOSPC, errno.EDQUOT) else ":"
        where = f"{verb} {exc.filename}" if exc.filename else ""
        typer.echo(f"tipforge: error: {exc.strerror or os.strerror(exc.errno or 0)}{where}",
                   err=True)
        raise typer.Exit(code=1) from None
    except Exception:
        typer.echo(traceback.format_exc(), err=True, nl=False)
        raise typer.Exit(code=1) from None


def _prefect_environment(verbose: bool = False) -> None:
    os.environ.setdefault("PREFECT_HOME", str(Path.cwd() / ".prefect"))
    for key, value in PREFECT_DEFAULTS.items():
        os.environ.setdefault(key, value)
    if verbose:
        os.environ["PREFECT_LOGGING_HANDLERS_CONSOLE_LEVEL"] = "INFO"


@contextmanager
def _progress_bars() -> Iterator[Callable[[str, int, int, str], None]]:
    """Rich progress bars, one per stage, fed by :mod:`flows.progress`."""
    from flows import progress
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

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


def _stop_now(run_dir: str | None, signum: int, frame: Any) -> None:
    """Ctrl-C while a flow runs: record the run interrupted, say so in one line and exit at
    once (130). Plans still running are abandoned, not waited for; every finished one is
    already in its part file (atomic writes), the API server stops with this process
    (flows.guard), and running the command again resumes from the cache. (SIGTERM stays
    Prefect's: its flow engine handles it while a flow runs.)"""
    name = signal.Signals(signum).name
    where = ""
    if run_dir:
        try:
            from tipforge.runs import record_interrupted

            record_interrupted(run_dir, f"stopped by {name}")
            where = f" ({run_dir})"
        except Exception:  # stopping matters more than the record: the next read settles it
            pass
        _drop_if_unstarted(Path(run_dir))
        where = where if Path(run_dir).is_dir() else ""
    try:  # the signal may come inside a write to these very streams
        sys.stdout.flush()
    except Exception:
        pass
    os.write(2, f"tipforge: error: stopped by {name}; finished work is kept: run the command "
                f"again to resume{where}\n".encode())
    os._exit(128 + signum)


def _run_flow(flow: Any, runner: str, workers: int | None, dask_address: str | None,
              **parameters: Any) -> Any:
    """Run a flow on the chosen task runner (returning its final state) and settle the API
    before the command exits; the flow's own exception, if it raised one, is raised here.
    Ctrl-C stops it at once (:func:`_stop_now`)."""
    from flows.runners import task_runner
    from flows.runtime import api_server, settle

    stop = partial(_stop_now, parameters.get("run_dir"))
    before = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT,)}
    try:
        with api_server(runner, dask_address), _progress_bars():
            state = flow.with_options(task_runner=task_runner(runner, workers, dask_address))(
                **parameters, return_state=True)
            settle(getattr(state.state_details, "flow_run_id", None))
    finally:  # a caller's own handlers back (the command line called in-process, as in tests)
        for sig, handler in before.items():
            signal.signal(sig, handler)
    result = state.result(raise_on_failure=False)
    if isinstance(result, BaseException):
        raise result
    return state


def _check_runner(runner: str, workers: int | None, dask_address: str | None) -> None:
    from flows.runners import task_runner
    from flows.runtime import check_api_for_workers

    task_runner(runner, workers, dask_address)
    check_api_for_workers(runner, dask_address)


def _print_run(run_dir: Path, design: bool = True) -> None:
    from reports.summary import evaluation_summary, recommendation_lines, stability_summary

    if design:
        _print_design(run_dir)
    if not (run_dir / "plans.parquet").is_file():
        return
    summary = evaluation_summary(run_dir)
    errors = f", {summary['errors']} of them internal errors" if summary.get("errors") else ""
    typer.echo(f"  {summary['plans']} plans ({summary['feasible']} feasible, "
               f"{summary['failed']} failed{errors})")
    for r in summary["pairs"]:
        rms = ("-" if r["median_rms_mm"] is None
               else f"{r['median_rms_mm']:.3f} mm (mean {r['mean_rms_mm']:.3f})")
        force = ("-" if r["median_break_force_n"] is None
                 else f"{r['median_break_force_n']:.1f} N (mean {r['mean_break_force_n']:.1f})")
        typer.echo(f"  {r['pair']:<10} median planner residual {rms}, median break force "
                   f"{force}")
    for line in stability_summary(run_dir):
        typer.echo(f"  {line}")
    for line in recommendation_lines(run_dir):
        typer.echo(f"  {line}")


def _print_design(run_dir: Path) -> None:
    from reports.summary import design_summary

    from tipforge import store

    n = store.read_table(run_dir, "contact_areas").num_rows
    typer.echo(f"  {n} contact areas, difference matrix {n} × {n}")
    chosen = next(r for r in store.read_table(run_dir, "elbow").to_pylist() if r["chosen"])
    typer.echo(f"  contact primitives: K = {chosen['k']} by the elbow of W(K) "
               f"({'proven optimal' if chosen['optimal'] else chosen['status']})")
    for r in design_summary(run_dir):
        typer.echo(f"  fingertip {r['fingertip']}: {r['areas']} areas, RMS residual "
                   f"{r['designed_rms_mm']:.3f} mm (least-squares fit: "
                   f"{r['least_squares_rms_mm']:.3f} mm, flat: {r['flat_rms_mm']:.3f} mm)")
    typer.echo(f"  printable STL/3MF: {run_dir / 'fingertips'}")


def _checked_design(training: Path | None, seed: int, density: float, k: int | None,
                    hops: int) -> str:
    """The training catalog, checked with the design's parameters (before any run exists)."""
    from tipforge import designing

    path = str(training) if training else str(shipped_catalog("training"))
    params = designing.DesignParams(density=density, seed=seed, k=k, hops=hops)
    designing.check_training(load_catalog(path), params)
    return path


def _checked_evaluation(benchmark: Path | None, seed: int, iterations: int,
                        robustness_samples: int, pairs: list[str] | None, planner: str,
                        gripper: Path | None, fingertips: list[str] | None) -> str:
    """The benchmark catalog, checked with the evaluation's parameters and, when the designs
    exist (``fingertips``), the pairs' fingertips (before any run exists)."""
    from tipforge import evaluation

    path, grip = evaluation.inputs(str(benchmark) if benchmark else None, planner,
                                   str(gripper) if gripper else None)
    params = evaluation.evaluate_params(seed, iterations, robustness_samples, pairs, planner,
                                        grip)
    evaluation.check_pairs(params, fingertips)
    return path


def _reserve(runs_root: str) -> Path:
    from tipforge.runs import new_run_dir

    return new_run_dir(runs_root)


def _drop_if_unstarted(run_dir: Path) -> None:
    """Remove a reserved run directory that no flow started in (nothing was recorded)."""
    if run_dir.is_dir() and not any(run_dir.iterdir()):
        shutil.rmtree(run_dir, ignore_errors=True)


def _outcome(state: Any, what: str) -> None:
    if state.is_failed():
        raise _Exit(1, f"{what} finished with failures: {state.message}")


@app.command()
def run(
    training: Training = None,
    benchmark: Benchmark = None,
    runs_root: RunsRoot = "runs",
    seed: Seed = DEFAULT_SEED,
    density: Density = SAMPLING_DENSITY,
    k: FixedK = None,
    hops: Hops = BASIN_HOPS,
    iterations: Iterations = PIPELINE_PLANNER_ITERATIONS,
    robustness_samples: RobustnessSamples = PIPELINE_ROBUSTNESS_SAMPLES,
    pair: Pairs = None,
    planner: Planner = "realistic",
    gripper: Gripper = None,
    physics: Annotated[bool, typer.Option(
        "--physics", help="Check the pull test in MuJoCo after the evaluation (opt-in; needs "
        "tipforge[physics])")] = False,
    k_sweep: Annotated[str | None, typer.Option(
        help="Design every K of a range (2..6) or list (2,3,5) on the same training areas, "
             "one run each, and say which K holds the most objects with the fewest prints")
    ] = None,
    runner: Runner = "threads", workers: Workers = None, dask_address: DaskAddress = None,
    verbose: Verbose = False,
) -> None:
    """Run the pipeline (design → evaluate → report) and print where its report is.

    Finished work is reused: a re-run with the same inputs and parameters takes its results
    from Prefect's cache, as does a run started again after a crash.
    """
    if k_sweep is not None:
        return _run_sweep(k_sweep, training=training, benchmark=benchmark,
                          runs_root=runs_root, seed=seed, density=density, k=k, hops=hops,
                          iterations=iterations, robustness_samples=robustness_samples,
                          pair=pair, planner=planner, gripper=gripper, physics=physics,
                          runner=runner, workers=workers, dask_address=dask_address,
                          verbose=verbose)
    with _command():
        _prefect_environment(verbose)
        from tipforge.evaluation import possible_fingertips

        _check_runner(runner, workers, dask_address)
        if physics:
            _check_physics()
        train = _checked_design(training, seed, density, k, hops)
        bench = _checked_evaluation(benchmark, seed, iterations, robustness_samples, pair,
                                    planner, gripper, possible_fingertips(
                                        load_catalog(train), k))
        from flows.pipeline import pipeline

        run_dir = _reserve(runs_root)
        typer.echo(f"tipforge run → {run_dir}")
        try:
            state = _run_flow(pipeline, runner, workers, dask_address, training=train,
                              benchmark=bench, run_dir=str(run_dir), seed=seed, density=density,
                              k=k, iterations=iterations, robustness_samples=robustness_samples,
                              pairs=pair, planner=planner,
                              gripper=str(gripper) if gripper else None, physics=physics,
                              hops=hops)
        finally:
            _drop_if_unstarted(run_dir)
        _print_run(run_dir)
        if physics:
            from reports.summary import physics_agreement

            _print_agreement(physics_agreement(run_dir))
        typer.echo(f"output: {run_dir}")
        typer.echo(f"report: {run_dir / 'report.html'}")
        _outcome(state, "run")


def _run_sweep(text: str, *, training: Path | None, benchmark: Path | None, runs_root: str,
               seed: int, density: float, k: int | None, hops: int, iterations: int,
               robustness_samples: int, pair: list[str] | None, planner: str,
               gripper: Path | None, physics: bool, runner: str, workers: int | None,
               dask_address: str | None, verbose: bool) -> None:
    """``tipforge run --k-sweep``: the options checked for every K before any run exists, one
    run directory per K and the sweep's directory reserved, the ``k-sweep`` flow run."""
    with _command():
        _prefect_environment(verbose)
        from tipforge.runs import new_run_dir
        from tipforge.sweep import parse_k_sweep

        ks = parse_k_sweep(text)
        for other, given in (("--k", k is not None), ("--pair", bool(pair)),
                             ("--physics", physics)):
            if given:
                raise TipforgeError(f"--k-sweep: {other} cannot be given with it (the sweep "
                                    f"sets K, its pairs follow from K, --physics checks one run)")
        _check_runner(runner, workers, dask_address)
        train = ""
        for kk in ks:
            train = _checked_design(training, seed, density, kk, hops)
        bench = _checked_evaluation(benchmark, seed, iterations, robustness_samples, None,
                                    planner, gripper, None)
        from flows.sweep import k_sweep

        sweep_dir = new_run_dir(runs_root, prefix="sweep")
        run_dirs = {kk: _reserve(runs_root) for kk in ks}
        typer.echo(f"tipforge run --k-sweep {','.join(map(str, ks))} → {sweep_dir}")
        try:
            state = _run_flow(k_sweep, runner, workers, dask_address, sweep_dir=str(sweep_dir),
                              run_dirs={kk: str(d) for kk, d in run_dirs.items()},
                              training=train, benchmark=bench, seed=seed, density=density,
                              iterations=iterations, robustness_samples=robustness_samples,
                              planner=planner, gripper=str(gripper) if gripper else None,
                              hops=hops)
        finally:
            for d in (*run_dirs.values(), sweep_dir):
                _drop_if_unstarted(d)
        _print_sweep(sweep_dir, run_dirs)
        _outcome(state, "k sweep")


def _print_sweep(sweep_dir: Path, run_dirs: dict[int, Path]) -> None:
    from reports.sweep import sweep_lines

    for line in sweep_lines(sweep_dir, run_dirs):
        typer.echo(f"  {line}")
    typer.echo(f"sweep: {sweep_dir / 'sweep.html'}")


@app.command()
def design(
    training: Training = None,
    runs_root: RunsRoot = "runs",
    seed: Seed = DEFAULT_SEED,
    density: Density = SAMPLING_DENSITY,
    k: FixedK = None,
    hops: Hops = BASIN_HOPS,
    runner: Runner = "threads", workers: Workers = None, dask_address: DaskAddress = None,
    verbose: Verbose = False,
) -> None:
    """Design fingertips from a training catalog into a new run directory (no evaluation)."""
    with _command():
        _prefect_environment(verbose)
        _check_runner(runner, workers, dask_address)
        train = _checked_design(training, seed, density, k, hops)
        from flows.design import design as design_flow

        run_dir = _reserve(runs_root)
        typer.echo(f"tipforge design → {run_dir}")
        try:
            _run_flow(design_flow, runner, workers, dask_address, training=train,
                      run_dir=str(run_dir), seed=seed, density=density, k=k, k_max=K_MAX,
                      hops=hops)
        finally:
            _drop_if_unstarted(run_dir)
        _print_run(run_dir)
        typer.echo(f"output: {run_dir}")


@app.command()
def evaluate(
    run_dir: Annotated[Path, typer.Argument(help="A run directory with fingertip designs")],
    benchmark: Benchmark = None,
    seed: Seed = DEFAULT_SEED,
    iterations: Iterations = PIPELINE_PLANNER_ITERATIONS,
    robustness_samples: RobustnessSamples = PIPELINE_ROBUSTNESS_SAMPLES,
    pair: Pairs = None,
    planner: Planner = "realistic",
    gripper: Gripper = None,
    runner: Runner = "threads", workers: Workers = None, dask_address: DaskAddress = None,
    verbose: Verbose = False,
) -> None:
    """Plan and score every (benchmark object, fingertip pair) with RUN_DIR's fingertips, into
    RUN_DIR (plans already made with the same inputs are reused), and rebuild its report."""
    with _command():
        _prefect_environment(verbose)
        from tipforge import store

        if not (run_dir / "fingertips.parquet").is_file():
            raise TipforgeError(f"{run_dir} has no fingertip designs (fingertips.parquet); "
                                f"run `tipforge design` first")
        _check_runner(runner, workers, dask_address)
        bench = _checked_evaluation(benchmark, seed, iterations, robustness_samples, pair,
                                    planner, gripper,
                                    store.fingertip_names(run_dir / "fingertips.parquet"))
        from flows.evaluate import evaluate as evaluate_flow

        typer.echo(f"tipforge evaluate → {run_dir}")
        state = _run_flow(evaluate_flow, runner, workers, dask_address, run_dir=str(run_dir),
                          benchmark=bench, seed=seed, iterations=iterations,
                          robustness_samples=robustness_samples, pairs=pair, planner=planner,
                          gripper=str(gripper) if gripper else None)
        _print_run(run_dir, design=False)
        typer.echo(f"report: {run_dir / 'report.html'}")
        _outcome(state, "evaluate")


@app.command()
def physics(
    run_dir: Annotated[Path, typer.Argument(help="An evaluated run directory")],
    pair: Pairs = None,
    runner: Runner = "threads", workers: Workers = None, dask_address: DaskAddress = None,
    verbose: Verbose = False,
) -> None:
    """Simulate RUN_DIR's planned grasps in MuJoCo beside the model's pull test (default: the
    flat pair and the designed pair of lowest median residual), and rebuild its report."""
    with _command():
        _prefect_environment(verbose)
        from tipforge import evaluation
        from tipforge.runs import read_manifest
        from tipforge.runview import read_evaluated

        read_manifest(run_dir)
        if not (run_dir / "plans.parquet").is_file():
            raise TipforgeError(f"{run_dir} has no plans (plans.parquet); run `tipforge "
                                f"evaluate` first")
        _check_physics()
        evaluation.physics_pairs(read_evaluated(run_dir, "plans").to_pandas(), pair)
        _check_runner(runner, workers, dask_address)
        from flows.physics import physics as physics_flow

        typer.echo(f"tipforge physics → {run_dir}")
        state = _run_flow(physics_flow, runner, workers, dask_address, run_dir=str(run_dir),
                          pairs=pair)
        figures = state.result(raise_on_failure=False)
        if isinstance(figures, dict):
            _print_agreement(figures)
        typer.echo(f"report: {run_dir / 'report.html'}")
        _outcome(state, "physics")


@app.command()
def recommend(
    run_dir: Annotated[Path, typer.Argument(help="An evaluated run directory")],
    benchmark: Annotated[Path | None, typer.Option(
        help="Catalog of the objects to hold (default: the one the run was evaluated on); "
             "its objects must have been evaluated")] = None,
    mounts: Annotated[int, typer.Option(
        help="Pairs to choose for mounting, swapped between objects (a question of its own: "
             "every design printed)")] = DEFAULT_MOUNTS,
    print_: Annotated[int | None, typer.Option(
        "--print", help="Designs to choose for printing (a question of its own: flat is free, "
                        "any pair of the printed designs may be mounted; default: 2, or every "
                        "design where there are fewer)")] = None,
    load: Annotated[float | None, typer.Option(
        help="A fixed load (N) every grasp must hold in every paper direction (default: the "
             "object's weight × the safety factor)")] = None,
    safety_factor: Annotated[float, typer.Option(
        help="Factor on an object's weight for its load")] = LOAD_SAFETY_FACTOR,
    density: Annotated[float, typer.Option(
        help="kg/m³ of an object whose catalog entry states no mass")] = OBJECT_DENSITY,
    runner: Runner = "threads", verbose: Verbose = False,
) -> None:
    """Which pairs to mount and which designs to print so that the most of RUN_DIR's
    benchmark objects are held (exact, with the greedy answer beside it), into RUN_DIR's
    coverage and recommendation tables and its report."""
    with _command():
        _prefect_environment(verbose)
        from reports.summary import recommendation_lines

        from tipforge import coverage, recommendation
        from tipforge.runs import read_manifest
        from tipforge.runview import read_evaluated

        manifest = read_manifest(run_dir)
        if not (run_dir / "plans.parquet").is_file():
            raise TipforgeError(f"{run_dir} has no plans (plans.parquet); run `tipforge run` or "
                                f"`tipforge evaluate` first")
        coverage.LoadRule(load, safety_factor, density)  # its values checked before any work
        evaluated = manifest.get("catalogs", {}).get("benchmark", {}).get("path")
        if benchmark is None and evaluated is None:
            raise TipforgeError(f"recommend: {run_dir} records no evaluation: run `tipforge "
                                f"evaluate` first")
        catalog = load_catalog(benchmark or evaluated)
        plans = read_evaluated(run_dir, "plans", catalog.name).to_pandas()
        designs = tuple(dict.fromkeys(t for t in (*plans.tip_a, *plans.tip_b)
                                      if t != recommendation.FLAT))
        recommendation.check_budgets(designs, mounts, print_)
        coverage.check_evaluated(catalog.objects, plans, str(run_dir))
        _check_runner(runner, None, None)
        from flows.recommend import recommend as recommend_flow

        typer.echo(f"tipforge recommend → {run_dir}")
        _run_flow(recommend_flow, runner, None, None, run_dir=str(run_dir),
                  benchmark=str(benchmark) if benchmark else None, load=load,
                  safety_factor=safety_factor, density=density, mounts=mounts, prints=print_)
        for line in recommendation_lines(run_dir):
            typer.echo(f"  {line}")
        typer.echo(f"report: {run_dir / 'report.html'}")


def _check_physics() -> None:
    try:
        import coacd  # noqa: F401
        import mujoco  # noqa: F401
    except ImportError as exc:
        raise TipforgeError(f"physics: needs MuJoCo and CoACD (pip install "
                            f"'tipforge[physics]'): {exc}") from None


def _print_agreement(figures: dict[str, Any]) -> None:
    """The physics check's agreement figures (:func:`tipforge.physics.agreement`)."""
    for d, v in figures["directions"].items():
        rho = ("undefined (" + v["constant"] + ")" if v.get("spearman") is None
               else f"{v['spearman']:.2f}")
        typer.echo(f"  {d}: Spearman {rho} over {v['plans']} plans, median MuJoCo / model "
                   f"{_fmt_ratio(v['median_ratio'])}")
    typer.echo(f"  designed beats flat, both models agree: {figures['beats_flat_agree']}")


def _fmt_ratio(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="A finished run directory (runs/<run-id>)")],
) -> None:
    """Build RUN_DIR/report.html from the run's tables (and the runs index beside it)."""
    with _command():
        from reports import build_index, build_report
        from reports.build import ForeignIndexError

        from tipforge.runs import read_manifest

        read_manifest(run_dir)  # a run directory, or a clear error
        path = build_report(run_dir)
        try:
            build_index(run_dir.parent)
        except ForeignIndexError as exc:  # the report stands; the other file is kept
            typer.echo(f"tipforge: runs index not written: {exc}", err=True)
        typer.echo(f"report: {path}")


@app.command()
def export(
    run_dir: Annotated[Path, typer.Argument(help="A run directory with fingertip designs")],
    out: Annotated[Path, typer.Option(help="Directory to write the files into")] = Path("."),
    fingertip: Annotated[list[str] | None, typer.Option(
        help="Fingertip to export, e.g. II (repeatable; default: all, flat included)")] = None,
) -> None:
    """Write printable fingertip solids (STL and 3MF, millimetres) of RUN_DIR's designs."""
    with _command():
        from tipforge import designing, store

        path = run_dir / "fingertips.parquet"
        if not path.is_file():
            raise TipforgeError(f"{run_dir} has no fingertip designs (fingertips.parquet)")
        above = next((p for p in (out, *out.parents) if p.exists()), out)
        if not above.is_dir():
            raise TipforgeError(f"export --out {out}: expected a directory, but {above} is a "
                                f"file")
        for name in fingertip or store.fingertip_names(path):
            row = designing.stored_fingertip(path, name)
            for f in designing.export_printables(out, name, store.design_from_row(row)):
                typer.echo(f"fingertip {name}: {f}")


@app.command()
def serve(
    cron: Annotated[str, typer.Option(
        help="Schedule of the pipeline deployment (cron, server time zone UTC)")] = "0 2 * * *",
    evaluate_cron: Annotated[str | None, typer.Option(
        help="Schedule of the evaluate deployment (default: none, run on demand)")] = None,
    evaluate_run_dir: Annotated[Path | None, typer.Option(
        help="Run whose designs the scheduled evaluate deployment re-plans")] = None,
    training: Training = None,
    benchmark: Benchmark = None,
    runs_root: Annotated[str, typer.Option(
        help="Where scheduled runs write: a path or a file:// URL")] = "runs",
    verbose: Verbose = False,
) -> None:
    """Serve the pipeline and evaluate deployments against a running Prefect server.

    Start the server first (`make server`, bound to 127.0.0.1) and export
    PREFECT_API_URL=http://127.0.0.1:4200/api. Runs: `prefect deployment run pipeline/tipforge`.
    """
    with _command():
        _prefect_environment(verbose)
        if not os.environ.get("PREFECT_API_URL"):
            raise TipforgeError("tipforge serve needs a running Prefect server: start one with "
                                "`make server` and export PREFECT_API_URL=http://127.0.0.1:4200"
                                "/api")
        from flows.runtime import check_api_reachable
        from flows.serve import serve_deployments

        check_api_reachable()

        root = str(Path(runs_root).resolve()) if "://" not in runs_root else runs_root
        serve_deployments(cron=cron, evaluate_cron=evaluate_cron,
                          evaluate_run_dir=(str(evaluate_run_dir.resolve())
                                            if evaluate_run_dir else None),
                          training=str((training or shipped_catalog("training")).resolve()),
                          benchmark=str((benchmark or shipped_catalog("benchmark")).resolve()),
                          runs_root=root)


@catalog_app.command("check")
def catalog_check(
    paths: Annotated[list[Path] | None, typer.Argument(help="Catalog files (default: shipped)")]
    = None,
) -> None:
    """Validate catalog files and build every object's mesh."""
    with _command():
        from tipforge.gripper import GripperSpec, load_gripper, width_lower_bound
        from tipforge.shapes import build_mesh

        for path in paths or [shipped_catalog("training"), shipped_catalog("benchmark")]:
            cat = load_catalog(path)
            grip = GripperSpec() if cat.gripper is None else load_gripper(cat.gripper)
            for obj in cat.objects:
                mesh = build_mesh(obj)
                width = width_lower_bound(mesh)
                fits = ("" if width is None or width <= grip.opening_max else
                        f", too large for gripper {grip.name!r} (at least {width * 1e3:.1f} mm "
                        f"wide in every direction, it opens {grip.opening_max * 1e3:.1f} mm)")
                typer.echo(f"{cat.name}: {obj.name}: {len(mesh.faces)} faces, "
                           f"extents {[round(float(e), 4) for e in mesh.extents]} m, "
                           f"watertight={mesh.is_watertight}, grasps={len(obj.grasps)}{fits}")
            typer.echo(f"{path}: ok ({len(cat.objects)} objects)")


def main() -> None:
    """Entry point of the ``tipforge`` script."""
    sys.exit(app(prog_name="tipforge", standalone_mode=True))


if __name__ == "__main__":
    main()
