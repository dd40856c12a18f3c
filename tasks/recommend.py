"""Task of the recommendation: which pairs to mount and which designs to print for the
objects of a catalog (:mod:`tipforge.coverage`, :mod:`tipforge.recommendation`)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tipforge import coverage
from tipforge.app import recommending
from tipforge.app.runview import RunView
from tipforge.catalog import load_catalog


# not cached: it reads the run's plans and stability tables, which its inputs do not name
@task(name="recommend", cache_policy=NO_CACHE)
def recommend(run_dir: Path, benchmark: str, rule: coverage.LoadRule, mounts: int,
              prints: int | None) -> dict[str, pa.Table]:
    """The ``coverage`` and ``recommendation`` tables of the run for ``benchmark``'s
    objects."""
    catalog = load_catalog(benchmark)
    view = RunView.load(run_dir, catalog.name)
    return recommending.recommendation_tables(
        catalog.objects, view.table("plans").to_pandas(), view.table("stability").to_pandas(),
        rule, mounts, prints, str(run_dir))


@task(name="recommend-catalog", cache_policy=NO_CACHE)
def catalog(run_dir: Path, benchmark: str | None) -> str:
    """The catalog whose objects a recommendation is for: the given one, else the one the
    run's last evaluation read."""
    from tipforge.app.runs import load_manifest

    if benchmark:
        return benchmark
    record = load_manifest(run_dir).benchmark
    if record is None or record.path is None:
        raise coverage.CoverageError(f"recommend: {run_dir} records no evaluation: run "
                                     f"`tipforge evaluate` first")
    return record.path
