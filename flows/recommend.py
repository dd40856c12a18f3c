"""The ``recommend`` flow: which pairs to mount and which designs to print for a catalog's
objects, from an evaluated run's plans; recorded in the manifest and the report rebuilt. The
evaluate flow ends with the same step under the default load and budgets."""

from __future__ import annotations

from pathlib import Path

from prefect import flow

from flows.stage import recorded_steps, report
from tasks import persist
from tasks import recommend as t
from tipforge.coverage import LoadRule
from tipforge.defaults import DEFAULT_MOUNTS, GRAVITY, LOAD_SAFETY_FACTOR, OBJECT_DENSITY


def recommend_steps(run: Path, benchmark: str, rule: LoadRule, mounts: int,
                    prints: int | None) -> Path:
    """The coverage and the recommendation, computed and written; returns the latter's
    table."""
    tables = t.recommend.submit(run, benchmark, rule, mounts, prints).result()
    return persist.write_tables.submit(run, tables).result()["recommendation"]


def run_recommend(run: Path, benchmark: str, rule: LoadRule, mounts: int,
                  prints: int | None) -> Path:
    """The recommendation as a stage of its own (it does not change the run's outcome)."""
    parameters = {"load_n": rule.load, "safety_factor": rule.safety_factor,
                  "density": rule.density, "gravity": GRAVITY, "mounts": mounts,
                  "prints": prints}
    persist.begin_stage.submit(run, "recommend", parameters, {"recommend": benchmark}, None,
                               optional=True).result()
    path, seconds = recorded_steps(run, "recommend", recommend_steps, run, benchmark, rule,
                                   mounts, prints, restore=True)
    persist.end_stage.submit(run, "recommend", "completed", "", {"recommend": seconds},
                             final=False, restore=True).result()
    return path


@flow(name="recommend", log_prints=True)
def recommend(run_dir: str, benchmark: str | None = None, load: float | None = None,
              safety_factor: float = LOAD_SAFETY_FACTOR, density: float = OBJECT_DENSITY,
              mounts: int = DEFAULT_MOUNTS, prints: int | None = None) -> str:
    """Recommend for ``benchmark``'s objects (default: the catalog the run was evaluated on)
    which ``mounts`` pairs to mount and which ``prints`` designs to print; writes the
    ``coverage`` and ``recommendation`` tables and rebuilds the report."""
    run = Path(run_dir)
    path = t.catalog.submit(run, benchmark).result()
    table = run_recommend(run, path, LoadRule(load, safety_factor, density), mounts, prints)
    report(run, publish=False)
    return str(table)
