"""Tasks of a K sweep: every K's coverage against the designs printed, and the sweep's page
(:mod:`tipforge.app.sweep`)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.persist import IO
from tipforge.app import store, sweep


# not cached: it reads the runs' recommendation tables, which its inputs do not name
@task(name="sweep-table", cache_policy=NO_CACHE)
def sweep_table(run_dirs: dict[int, Path]) -> pa.Table:
    """The ``sweep`` table: each K's exact and greedy coverage per number of prints (a K whose
    run has no recommendation, because it failed, is left out)."""
    rows = []
    for k, run in run_dirs.items():
        if not (Path(run) / "recommendation.parquet").is_file():
            continue
        rows += sweep.sweep_rows(k, Path(run).name,
                                 store.read_table(run, "recommendation").to_pylist())
    return store.rows_table("sweep", rows)


@task(name="sweep-page", **IO)
def sweep_page(sweep_dir: Path, run_dirs: dict[int, Path]) -> Path:
    """``sweep.html`` in the sweep's directory: the verdict, the curves, links to the runs."""
    from reports.sweep import build_sweep

    return build_sweep(sweep_dir, run_dirs)
