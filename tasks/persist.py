"""Persistence tasks: write results and the run's record into the run directory. Retried,
because a write can fail transiently (a full or remote file system); never cached, so every run
holds its own tables."""

from __future__ import annotations

import traceback
from pathlib import Path
from typing import Any

import pyarrow as pa
from prefect import get_run_logger, task
from prefect.cache_policies import NO_CACHE

from tipforge.app import evaluation, plan_parts, runs, store
from tipforge.errors import TipforgeError
from tipforge.fingertip import Design
from tipforge.printing import write_printables

#: Two retries a second apart ride out a brief file-system hiccup; a real failure still fails
#: within seconds.
IO: dict[str, Any] = {"retries": 2, "retry_delay_seconds": 1, "cache_policy": NO_CACHE}


@task(name="reserve-run", **IO)
def reserve_run(runs_root: str) -> Path:
    """A new run directory under ``runs_root``."""
    return runs.new_run_dir(runs_root)


@task(name="begin-stage", task_run_name="begin-{stage}", **IO)
def begin_stage(run_dir: Path, stage: str, parameters: dict[str, Any],
                catalogs: dict[str, str | None], seed: int | None,
                optional: bool = False, config: dict[str, Any] | None = None
                ) -> dict[str, Any]:
    """Record in the manifest that ``stage`` starts: its parameters, seed, the catalogs it
    reads (by path; their digests are taken now) and its run configuration; an ``optional``
    stage (a check) does not decide the run's outcome."""
    return runs.begin_stage(run_dir, stage, parameters, runs.catalog_records(catalogs), seed,
                            optional=optional, config=config)


@task(name="end-stage", task_run_name="end-{stage}", **IO)
def end_stage(run_dir: Path, stage: str, status: str, message: str,
              timings: dict[str, float], final: bool = True,
              restore: bool = False) -> dict[str, Any]:
    """Record how ``stage`` ended and its timings (and, when ``final``, the run's outcome;
    with ``restore``, the outcome it had before the stage)."""
    return runs.end_stage(run_dir, stage, status, message, timings, final, restore)


@task(name="record-failure", **IO)
def record_failure(run_dir: Path, message: str) -> dict[str, Any]:
    """Record that the run failed after its stages (its report could not be written)."""
    return runs.record_failure(run_dir, message)


@task(name="record-timing", task_run_name="record-timing-{name}", **IO)
def record_timing(run_dir: Path, name: str, seconds: float) -> dict[str, Any]:
    """A timing of the run (e.g. the report's build) in its manifest."""
    return runs.record_timing(run_dir, name, seconds)


@task(name="export-fingertip", task_run_name="export-fingertip-{name}", **IO)
def export_fingertip(run_dir: Path, name: str, design: Design) -> list[Path]:
    """The printable STL and 3MF of one fingertip (``run_dir/fingertips/``)."""
    return write_printables(Path(run_dir) / "fingertips", name, design)


# not retried: the file is the run's own, so a missing or damaged one is there on every try
@task(name="read-designs", cache_policy=NO_CACHE)
def read_designs(run_dir: Path) -> dict[str, Design]:
    """The run's fingertip designs by name (its ``fingertips`` table), read once for the
    evaluation."""
    return store.load_designs(Path(run_dir) / "fingertips.parquet")


@task(name="write-plan", task_run_name="write-plan-{obj.name}-{pair[0]}-{pair[1]}", **IO)
def write_plan(run_dir: Path, obj: Any, pair: tuple[str, str],
               outcome: evaluation.PlanOutcome | BaseException,
               params: evaluation.EvaluateParams, run_id: str, benchmark: str) -> str:
    """One (object, pair)'s part files of the ``benchmark`` catalog; returns the line of
    progress that says how it went. A plan that was not made is recorded with its reason: bad
    input as "failed", anything else as an internal "error", a bug whose traceback goes to the
    log (the object's other plans and every other object go on); ``outcome`` is the exception
    itself when its object's task raised."""
    if isinstance(outcome, BaseException):
        bug = not isinstance(outcome, TipforgeError)
        outcome = evaluation.PlanOutcome(pair, reason=str(outcome), internal=bug, traceback="".join(
            traceback.format_exception(outcome)) if bug else "")
    if outcome.internal:
        get_run_logger().error(f"internal error planning {obj.name!r} × "
                               f"{evaluation.pair_name(*pair)}\n{outcome.traceback}")
    tables = evaluation.outcome_tables(obj, outcome, params, run_id)
    plan_parts.write_plan_parts(run_dir, obj.name, evaluation.pair_name(*pair), tables, benchmark)
    return evaluation.plan_message(obj.name, pair, tables)


@task(name="merge-plans", **IO)
def merge_plans(run_dir: Path, keys: list[str], benchmark: str) -> Path:
    """The part files of the given keys as the ``benchmark`` catalog's rows of the run's plan
    tables, beside every other catalog's."""
    return plan_parts.merge_plans(run_dir, keys, benchmark)


@task(name="name-unnamed-rows", **IO)
def name_unnamed_rows(run_dir: Path) -> None:
    """Rows of a run from before tables named their benchmark get the catalog the run's last
    evaluation read (before a new evaluation begins)."""
    from tipforge.app.runview import BENCHMARK_TABLES

    if not (Path(run_dir) / runs.MANIFEST).is_file():
        return
    benchmark = runs.load_manifest(run_dir, settle=False).evaluated_benchmark
    if benchmark is not None:
        plan_parts.name_unnamed_rows(run_dir, BENCHMARK_TABLES, benchmark)


@task(name="write-tables", **IO)
def write_tables(run_dir: Path, tables: dict[str, pa.Table]) -> dict[str, Path]:
    """Tables of the run, each written whole (a stage's result once it ends)."""
    return {name: store.write_table(run_dir, name, t) for name, t in tables.items()}
