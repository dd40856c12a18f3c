"""The ``k-sweep`` flow: the pipeline for every K of a sweep, each in its own run directory
(the training areas and their differences computed once, from the cache), then the sweep's
table and page: which K holds the most benchmark objects with the fewest designs printed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow
from prefect.states import Completed, Failed, State

from flows import progress
from flows.pipeline import pipeline_steps
from tasks import persist
from tasks import sweep as t
from tipforge.app.run_config import run_config
from tipforge.app.sweep import sweep_config
from tipforge.errors import TipforgeError


@flow(name="k-sweep", log_prints=True)
def k_sweep(sweep_dir: str, run_dirs: dict[int, str], config: dict[str, Any] | None = None
            ) -> State[dict[str, Any]]:
    """The pipeline of ``config`` (a run configuration: :mod:`tipforge.app.run_config`; its K, pairs
    and physics set by the sweep) with K primitives into ``run_dirs[K]`` for every K, each
    evaluated on the benchmark and recommended, then ``sweep_dir``'s ``sweep`` table and
    ``sweep.html``."""
    cfg = run_config(config, "the k-sweep flow's config")
    runs = {int(k): Path(d) for k, d in run_dirs.items()}
    failed = []
    for done, (k, run) in enumerate(runs.items(), start=1):
        try:
            state = pipeline_steps(run, sweep_config(cfg, k))
            if state.is_failed():
                failed.append(f"K = {k}: {state.message}")
        except TipforgeError as exc:  # that K's failure (recorded in its run); the others go on
            failed.append(f"K = {k}: {exc}")
        progress.step("k sweep", done, len(runs), f"K = {k}: {run.name}")
    table = t.sweep_table.submit(runs).result()
    persist.write_tables.submit(Path(sweep_dir), {"sweep": table}).result()
    page = t.sweep_page.submit(Path(sweep_dir), runs).result()
    result = {"sweep_dir": sweep_dir, "page": page}
    if failed:
        return Failed(message="; ".join(failed)[:500], data=result)
    return Completed(message=f"sweep: {page}", data=result)
