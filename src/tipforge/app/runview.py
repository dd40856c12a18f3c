"""One read model of a run (:class:`RunView`): its manifest, tables, designs, meshes and gripper,
each read once, for whatever reads a finished or running run (the report, the command line's
summaries, the physics check, the recommendation).

A run evaluated on several benchmark catalogs keeps every catalog's rows in its plan tables
and ``physics_check`` (:mod:`tipforge.app.store`: each row's ``benchmark``). A view shows one
evaluation: the rows of one benchmark, by default the one the run's last evaluation read (its
manifest's ``catalogs.benchmark``), together with rows from before the column existed (null:
a run of that age kept one benchmark's rows only, and the next evaluation names them).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc

from tipforge.app import store
from tipforge.app.manifest import Manifest
from tipforge.errors import StoreError

if TYPE_CHECKING:  # the view reads them only when asked: the command line stays light
    import pandas as pd
    import trimesh

    from tipforge.catalog import Catalog
    from tipforge.gripper import GripperSpec
    from tipforge.stability import StabilityParams

#: Tables whose rows belong to one benchmark catalog.
BENCHMARK_TABLES = (*store.PLAN_TABLES, "physics_check")


def evaluated_benchmark(manifest: Manifest | None) -> str | None:
    """The name of the catalog the run's last evaluation read (None: never evaluated, or no
    manifest)."""
    return None if manifest is None else manifest.evaluated_benchmark


def _rows_of(table: pa.Table, benchmark: str | None) -> pa.Table:
    if benchmark is None:
        return table
    column = table.column("benchmark")
    mask = pc.or_kleene(pc.is_null(column), pc.equal(column, benchmark))
    return table.filter(pc.fill_null(mask, False))


@dataclass(frozen=True)
class RunView:
    """A run as one of its evaluations sees it, each part read once on first use.

    ``manifest`` is None for tables without their run's record (a copied folder): every row of
    them is shown. ``benchmark`` is the catalog whose rows the benchmark tables give (default:
    the last evaluation's).
    """

    run_dir: Path
    manifest: Manifest | None
    benchmark: str | None
    _tables: dict[str, pa.Table] = field(default_factory=dict, repr=False, compare=False)
    _meshes: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def load(cls, run_dir: str | Path, benchmark: str | None = None,
             settle: bool = False) -> RunView:
        """The view of ``run_dir`` (its manifest read now; with ``settle`` a run whose process
        is gone is recorded interrupted first, :func:`tipforge.app.runs.read_manifest`)."""
        from tipforge.app.runs import load_manifest

        run = Path(run_dir)
        try:
            manifest: Manifest | None = load_manifest(run, settle=settle)
        except StoreError:
            if (run / "manifest.json").is_file():
                raise  # a record that is there but unreadable is an error naming its file
            manifest = None
        return cls(run_dir=run, manifest=manifest,
                   benchmark=benchmark or evaluated_benchmark(manifest))

    def has(self, name: str) -> bool:
        """Whether the run has table ``name``."""
        return (self.run_dir / f"{name}.parquet").is_file()

    def table(self, name: str) -> pa.Table:
        """Table ``name`` (for a benchmark's table, the rows of :attr:`benchmark` and those from
        before the column); an error naming the file where it is missing or of another
        schema (:func:`tipforge.app.store.read_table`)."""
        if name not in self._tables:
            table = store.read_table(self.run_dir, name)
            self._tables[name] = (_rows_of(table, self.benchmark)
                                  if name in BENCHMARK_TABLES else table)
        return self._tables[name]

    def frame(self, name: str) -> pd.DataFrame | None:
        """Table ``name`` as a DataFrame, None where the run has none."""
        return self.table(name).to_pandas() if self.has(name) else None

    @cached_property
    def designs(self) -> dict[str, Any]:
        """The run's fingertip designs by name (empty before the design stage wrote them)."""
        path = self.run_dir / "fingertips.parquet"
        return store.load_designs(path) if path.is_file() else {}

    @cached_property
    def catalog_path(self) -> str | None:
        """The benchmark catalog the last evaluation read, by path (None: none recorded)."""
        record = None if self.manifest is None else self.manifest.benchmark
        return None if record is None else record.path

    @cached_property
    def catalog(self) -> Catalog:
        """The benchmark catalog the last evaluation read (its objects' meshes)."""
        from tipforge.catalog import load_catalog

        if self.catalog_path is None:
            raise StoreError(f"{self.run_dir} records no evaluation (no benchmark catalog in "
                             f"its manifest): run `tipforge evaluate` first")
        return load_catalog(self.catalog_path)

    def mesh(self, obj_name: str) -> trimesh.Trimesh:
        """The mesh of benchmark object ``obj_name``, built once: its true mesh (a scanned
        entry's too), or a cloud file's Poisson surface
        (:func:`tipforge.perception.object_mesh`)."""
        from tipforge.perception import object_mesh

        if obj_name not in self._meshes:
            self._meshes[obj_name] = object_mesh(self.catalog[obj_name])
        return self._meshes[obj_name]

    @cached_property
    def gripper(self) -> GripperSpec | None:
        """The gripper the last evaluation planned with, as recorded (None: the paper's mode,
        or no evaluation)."""
        from tipforge.gripper import GripperSpec

        record = self._evaluate.get("planner", {}).get("gripper")
        return GripperSpec.from_dict(record) if isinstance(record, dict) else None

    @cached_property
    def stability_params(self) -> StabilityParams:
        """The stability model's parameters the last evaluation recorded (the defaults where
        it recorded none)."""
        from tipforge.stability import StabilityParams

        recorded = self._evaluate.get("stability")
        return StabilityParams(**recorded) if isinstance(recorded, dict) else StabilityParams()

    @property
    def _evaluate(self) -> Any:
        return {} if self.manifest is None else self.manifest.stage_parameters("evaluate")


def benchmark_counts(run_dir: str | Path) -> dict[str, int]:
    """Plans per benchmark catalog in the run's ``plans`` table (rows from before the column
    under "")."""
    if not (Path(run_dir) / "plans.parquet").is_file():
        return {}
    counts: dict[str, int] = {}
    for b in store.read_table(run_dir, "plans").column("benchmark").to_pylist():
        counts[b or ""] = counts.get(b or "", 0) + 1
    return counts
