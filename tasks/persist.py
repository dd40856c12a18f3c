"""Persistence tasks: write results into the run directory. Retried, because a write can fail
transiently (a full or remote file system); never cached, so every run holds its own tables."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tipforge import stages, store

#: Two retries a second apart ride out a brief file-system hiccup; a real failure still fails
#: within seconds.
IO: dict[str, Any] = {"retries": 2, "retry_delay_seconds": 1, "cache_policy": NO_CACHE}


@task(name="write-tables", **IO)
def write_tables(run_dir: Path, tables: dict[str, pa.Table]) -> dict[str, Path]:
    """Several tables of the run, by name."""
    return {name: store.write_table(run_dir, name, t) for name, t in tables.items()}


@task(name="merge-areas", **IO)
def merge_areas(run_dir: Path, tables: list[pa.Table]) -> Path:
    """The per-object contact areas as the run's ``contact_areas`` table."""
    return store.write_table(run_dir, "contact_areas", stages.merge_area_tables(tables))


@task(name="merge-differences", **IO)
def merge_differences(run_dir: Path, blocks: list[pa.Table], n: int) -> Path:
    """The difference blocks as the run's ``differences`` table."""
    return store.write_table(run_dir, "differences", stages.merge_difference_blocks(blocks, n))


@task(name="merge-fingertips", **IO)
def merge_fingertips(run_dir: Path, parts: list[dict[str, list[dict[str, Any]]]]
                     ) -> dict[str, Path]:
    """The designs as the run's ``fingertips`` and ``design_residuals`` tables."""
    return {name: store.write_table(run_dir, name, t)
            for name, t in stages.merge_rows(parts).items()}


@task(name="export-fingertip", task_run_name="export-fingertip-{name}", **IO)
def export_fingertip(run_dir: Path, name: str, fingertips_path: Path) -> list[Path]:
    """The printable STL and 3MF of one fingertip."""
    return stages.export_fingertip(run_dir, stages.stored_fingertip(fingertips_path, name))


@task(name="write-plan", task_run_name="write-plan-{obj_name}-{pair}", **IO)
def write_plan(run_dir: Path, obj_name: str, pair: str, tables: dict[str, pa.Table]) -> Path:
    """One (object, pair)'s part files."""
    return stages.write_plan_parts(run_dir, obj_name, pair, tables)


@task(name="merge-plans", **IO)
def merge_plans(run_dir: Path, keys: list[str]) -> Path:
    """The part files of the given (object, pair) keys as the run's plan tables."""
    return stages.merge_plans(run_dir, keys)


@task(name="start-run", **IO)
def start_run(training: str | None, benchmark: str | None, runs_root: str,
              run_dir: str | None, parameters: dict[str, Any]) -> dict[str, Any]:
    """Create the run directory (unless given) and its manifest, status "running"."""
    return stages.start_run(training, benchmark, runs_root, run_dir, parameters)


@task(name="finish-run", **IO)
def finish_run(run_dir: Path, status: str, message: str, timings: dict[str, float]) -> Path:
    """Record the run's outcome and timings in its manifest."""
    return stages.finish_run(run_dir, status, message, timings)
