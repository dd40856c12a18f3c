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
from tipforge import designing
from tipforge.catalog import shipped_catalog
from tipforge.defaults import (
    BASIN_HOPS,
    DEFAULT_SEED,
    PIPELINE_PLANNER_ITERATIONS,
    PIPELINE_ROBUSTNESS_SAMPLES,
    SAMPLING_DENSITY,
)
from tipforge.errors import TipforgeError


@flow(name="k-sweep", log_prints=True)
def k_sweep(sweep_dir: str, run_dirs: dict[int, str], training: str | None = None,
            benchmark: str | None = None, seed: int = DEFAULT_SEED,
            density: float = SAMPLING_DENSITY, iterations: int = PIPELINE_PLANNER_ITERATIONS,
            robustness_samples: int = PIPELINE_ROBUSTNESS_SAMPLES, planner: str = "realistic",
            gripper: str | None = None, hops: int = BASIN_HOPS) -> State[dict[str, Any]]:
    """Design with K primitives into ``run_dirs[K]`` for every K, evaluate each on the
    benchmark (default: shipped) and recommend, then write ``sweep_dir``'s ``sweep`` table and
    ``sweep.html``."""
    train = training or str(shipped_catalog("training"))
    runs = {int(k): Path(d) for k, d in run_dirs.items()}
    failed = []
    for done, (k, run) in enumerate(runs.items(), start=1):
        try:
            state = pipeline_steps(run, train, benchmark,
                                   designing.DesignParams(density=density, seed=seed, k=k,
                                                          hops=hops),
                                   {"seed": seed, "iterations": iterations,
                                    "robustness_samples": robustness_samples, "pairs": None,
                                    "planner": planner, "gripper": gripper}, physics=False)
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
