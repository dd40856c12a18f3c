"""The ``pipeline`` flow, the main job: design → evaluate → report, in one run directory, on one
task runner."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow
from prefect.states import Completed, Failed, State

from flows.design import run_design
from flows.evaluate import run_evaluate
from flows.physics import run_physics
from flows.stage import report
from tasks import persist
from tipforge import designing
from tipforge.catalog import shipped_catalog
from tipforge.defaults import (
    BASIN_HOPS,
    DEFAULT_SEED,
    PIPELINE_PLANNER_ITERATIONS,
    PIPELINE_ROBUSTNESS_SAMPLES,
    SAMPLING_DENSITY,
)


@flow(name="pipeline", log_prints=True)
def pipeline(training: str | None = None, benchmark: str | None = None,
             runs_root: str = "runs", run_dir: str | None = None, seed: int = DEFAULT_SEED,
             density: float = SAMPLING_DENSITY, k: int | None = None,
             iterations: int = PIPELINE_PLANNER_ITERATIONS,
             robustness_samples: int = PIPELINE_ROBUSTNESS_SAMPLES, pairs: list[str] | None = None,
             planner: str = "realistic", gripper: str | None = None,
             physics: bool = False, hops: int = BASIN_HOPS) -> State[dict[str, Any]]:
    """Design fingertips on the training catalog (default: shipped), evaluate them against the
    flat pair on the benchmark catalog (default: shipped), with ``physics`` check the pull
    test in MuJoCo (the flat pair and the designed pair of lowest median residual), and build
    the report, in a new directory under ``runs_root`` (a path or a ``file://`` URL) or in
    ``run_dir``."""
    params = designing.DesignParams(density=density, seed=seed, k=k, hops=hops)
    run = Path(run_dir) if run_dir else persist.reserve_run.submit(runs_root).result()
    return pipeline_steps(run, training or str(shipped_catalog("training")), benchmark, params,
                          {"seed": seed, "iterations": iterations,
                           "robustness_samples": robustness_samples, "pairs": pairs,
                           "planner": planner, "gripper": gripper}, physics)


def pipeline_steps(run: Path, training: str, benchmark: str | None,
                   params: designing.DesignParams, evaluate_in: dict[str, Any],
                   physics: bool) -> State[dict[str, Any]]:
    """Design, evaluate (and with ``physics`` check in MuJoCo) into ``run``, then its report;
    the final state says whether every plan was made."""
    run_design(run, training, params, final=False)
    state = run_evaluate(run, benchmark, evaluate_in)
    if physics:
        run_physics(run, None, optional=False)
    path = report(run)
    summary: Any = state.result(raise_on_failure=False)
    result = {**(summary if isinstance(summary, dict) else {}), "run_dir": run,
              "report": path}
    if state.is_failed():
        return Failed(message=state.message, data=result)
    return Completed(message=f"report: {path}", data=result)
