"""A run's plan parts and its benchmark-keyed plan tables.

Each (object, pair) plan of an evaluation is written as soon as it is done, as part files under
``parts/<catalog key>/`` (finished work is never lost; resume rests on them), and merged into
the run's plan tables when the stage ends. The plan tables and ``physics_check`` keep every
benchmark catalog's rows (each row's ``benchmark`` the catalog's ``catalog:`` name): an
evaluation on a catalog replaces that catalog's rows and keeps the others'.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc

from tipforge.app.store import (
    PLAN_TABLES,
    check_table,
    file_key,
    read_table,
    rows_table,
    write_table,
)
from tipforge.errors import StoreError


def part_key(obj_name: str, pair: str, benchmark: str) -> str:
    """The key of a benchmark's (object, pair) part: the catalog's folder under ``parts``
    (its name's :func:`file_key`), a slash, then the object's key and the pair (fingertip
    names are short ASCII); each file name stays under the file system's 255 bytes."""
    return f"{file_key(benchmark)}/{file_key(obj_name)}__{file_key(pair)}"


def _part(parts: Path, key: str, table: str) -> tuple[Path, str]:
    """(folder, table name) of table ``table`` of the part ``key``."""
    folder, _, name = key.rpartition("/")
    return parts / folder, f"{table}__{name}"


def _part_file(parts: Path, key: str, table: str) -> Path:
    folder, name = _part(parts, key, table)
    return folder / f"{name}.parquet"


def with_benchmark(table: pa.Table, benchmark: str | None) -> pa.Table:
    """``table`` with every row's ``benchmark`` set to the catalog's name."""
    column = pa.array([benchmark] * table.num_rows, pa.string())
    index = table.schema.get_field_index("benchmark")
    if index < 0:
        return table.append_column("benchmark", column)
    return table.set_column(index, "benchmark", column)


def write_plan_parts(run_dir: str | Path, obj_name: str, pair: str,
                     tables: Mapping[str, pa.Table], benchmark: str) -> Path:
    """One benchmark's (object, pair)'s tables as part files in ``run_dir/parts`` (finished
    work is never lost), each row labelled with the benchmark; ``plans`` is written last."""
    key = part_key(obj_name, pair, benchmark)
    path = Path(run_dir) / "parts"
    for table in (*PLAN_TABLES[1:], PLAN_TABLES[0]):
        folder, name = _part(Path(run_dir) / "parts", key, table)
        folder.mkdir(parents=True, exist_ok=True)
        path = write_table(folder, name, with_benchmark(tables[table], benchmark), schema=table)
    return path


def replace_benchmark_rows(run_dir: str | Path, name: str, table: pa.Table,
                           benchmark: str) -> Path:
    """Write ``run_dir/name`` as its other benchmarks' rows and ``table`` (``benchmark``'s new
    rows): nothing another catalog's evaluation stored is lost (rows without a benchmark are
    named first: :func:`name_unnamed_rows`)."""
    table = with_benchmark(check_table(name, table), benchmark)
    path = Path(run_dir) / f"{name}.parquet"
    if path.is_file():
        old = read_table(run_dir, name)
        column = old.column("benchmark")
        keep = pc.and_kleene(pc.is_valid(column), pc.not_equal(column, benchmark))
        kept = old.filter(pc.fill_null(keep, False))
        if kept.num_rows:
            table = pa.concat_tables([kept, table])
    return write_table(run_dir, name, table)


#: Tables computed from a run's plans, removed when its plans change.
DERIVED_FROM_PLANS = ("physics_check", "coverage", "recommendation")


def finished_plans(run_dir: str | Path) -> set[str]:
    """Part keys of the (object, pair) plans already written in ``run_dir``, of every
    benchmark (a part from before benchmarks had folders: its bare key)."""
    parts = Path(run_dir) / "parts"
    return {str(f.relative_to(parts).with_name(f.stem.removeprefix("plans__")))
            for f in parts.glob("**/plans__*.parquet")}


def merge_plans(run_dir: str | Path, keys: Sequence[str] | None = None,
                benchmark: str | None = None) -> Path:
    """Concatenate the part files of the given keys (default: all) into ``plans``,
    ``plan_points``, ``stability`` and ``robustness``, each (object, pair) once; with
    ``benchmark`` (the parts' catalog) as that benchmark's rows beside every other benchmark's
    (:func:`replace_benchmark_rows`)."""
    parts = Path(run_dir) / "parts"
    wanted = sorted(finished_plans(run_dir)) if keys is None else sorted(set(keys))
    missing = [k for k in wanted if not _part_file(parts, k, "plans").is_file()]
    if missing:
        raise StoreError(f"run {str(run_dir)!r} has no plan for {len(missing)} (object, pair) "
                         f"keys, e.g. {missing[0]!r}")
    path = Path(run_dir)
    # a physics check and a recommendation are of the plans they read: new plans make them
    # stale (an evaluation makes its recommendation again once its plans are merged)
    for derived in DERIVED_FROM_PLANS:
        if derived == "physics_check" and benchmark is not None:
            _drop_benchmark_rows(run_dir, derived, benchmark)
        else:
            (path / f"{derived}.parquet").unlink(missing_ok=True)
    for table in (*PLAN_TABLES[1:], PLAN_TABLES[0]):
        tables = [read_table(*_part(parts, k, table), schema=table) for k in wanted]
        merged = pa.concat_tables(tables) if tables else rows_table(table, [])
        path = (write_table(run_dir, table, merged) if benchmark is None else
                replace_benchmark_rows(run_dir, table, merged, benchmark))
    return path


def _drop_benchmark_rows(run_dir: str | Path, name: str, benchmark: str) -> None:
    """Remove ``benchmark``'s rows of a table (and the table once none is left)."""
    path = Path(run_dir) / f"{name}.parquet"
    if not path.is_file():
        return
    replace_benchmark_rows(run_dir, name, rows_table(name, []), benchmark)
    if read_table(run_dir, name).num_rows == 0:
        path.unlink(missing_ok=True)


def name_unnamed_rows(run_dir: str | Path, names: Sequence[str], benchmark: str) -> None:
    """Give the rows of tables ``names`` that have no benchmark (written before the column)
    the catalog they were evaluated on, ``benchmark``: done before any new evaluation, so an
    evaluation on another catalog, interrupted or not, keeps them as that catalog's."""
    for name in names:
        if not (Path(run_dir) / f"{name}.parquet").is_file():
            continue
        table = read_table(run_dir, name)
        column = table.column("benchmark")
        if column.null_count:
            write_table(run_dir, name, table.set_column(
                table.schema.get_field_index("benchmark"), "benchmark",
                pc.fill_null(column, benchmark)))
