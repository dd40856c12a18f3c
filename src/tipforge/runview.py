"""A run's tables as one of its evaluations sees them.

A run evaluated on several benchmark catalogs keeps every catalog's rows in its plan tables
and ``physics_check`` (:mod:`tipforge.store`: each row's ``benchmark``). Whatever reads them
for one evaluation (the report, the summaries, the physics check, the recommendation) reads
them here: the rows of one benchmark, by default the one the run's last evaluation read (its
manifest's ``catalogs.benchmark``), together with rows from before the column existed (null:
a run of that age kept one benchmark's rows only, and the next evaluation names them).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc

from tipforge import store
from tipforge.errors import StoreError

#: Tables whose rows belong to one benchmark catalog.
BENCHMARK_TABLES = (*store.PLAN_TABLES, "physics_check")


def evaluated_benchmark(manifest: dict[str, Any]) -> str | None:
    """The name of the catalog the run's last evaluation read (None: never evaluated)."""
    record = manifest.get("catalogs", {}).get("benchmark")
    name = record.get("name") if isinstance(record, dict) else None
    return str(name) if name is not None else None


def read_evaluated(run_dir: str | Path, name: str, benchmark: str | None = None) -> pa.Table:
    """Table ``name`` of ``run_dir``; for a benchmark's table, the rows of ``benchmark``
    (default: the last evaluation's) and those from before the column."""
    table = store.read_table(run_dir, name)
    if name not in BENCHMARK_TABLES:
        return table
    if benchmark is None:
        benchmark = evaluated_benchmark(_manifest(run_dir))
    if benchmark is None:
        return table
    column = table.column("benchmark")
    mask = pc.or_kleene(pc.is_null(column), pc.equal(column, benchmark))
    return table.filter(pc.fill_null(mask, False))


def benchmark_counts(run_dir: str | Path) -> dict[str, int]:
    """Plans per benchmark catalog in the run's ``plans`` table (rows from before the column
    under "")."""
    if not (Path(run_dir) / "plans.parquet").is_file():
        return {}
    counts: dict[str, int] = {}
    for b in store.read_table(run_dir, "plans").column("benchmark").to_pylist():
        counts[b or ""] = counts.get(b or "", 0) + 1
    return counts


def _manifest(run_dir: str | Path) -> dict[str, Any]:
    from tipforge.runs import read_manifest

    try:
        return read_manifest(run_dir, settle=False)
    except StoreError:  # a table without its run's record: all of its rows
        return {}
