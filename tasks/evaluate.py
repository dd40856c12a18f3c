"""Tasks of the evaluate stage: the jobs, and one grasp plan per (object, fingertip pair)
(:mod:`tipforge.evaluation`)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
from prefect import task
from prefect.cache_policies import NO_CACHE

from tasks.caching import COMPUTE
from tipforge import evaluation
from tipforge.catalog import CatalogObject, load_catalog


@task(name="evaluation-inputs", cache_policy=NO_CACHE)
def inputs(benchmark: str | None, planner: str, gripper: str | None) -> tuple[str, str | None]:
    """The benchmark catalog and gripper file an evaluation reads
    (:func:`tipforge.evaluation.inputs`)."""
    return evaluation.inputs(benchmark, planner, gripper)


@task(name="evaluation-jobs", cache_policy=NO_CACHE)
def jobs(benchmark: str, fingertips_path: Path, params: evaluation.EvaluateParams
         ) -> tuple[str, list[tuple[CatalogObject, tuple[str, str]]]]:
    """The benchmark catalog's name, and every (object, pair) of it to plan with the run's
    fingertips."""
    catalog = load_catalog(benchmark)
    return catalog.name, evaluation.evaluation_jobs(catalog, fingertips_path, params)


@task(name="plan-grasp", task_run_name="plan-{obj.name}-{pair[0]}-{pair[1]}", **COMPUTE)
def plan_grasp(fingertips_path: Path, obj: CatalogObject, pair: tuple[str, str],
               params: evaluation.EvaluateParams, run_id: str = "") -> dict[str, pa.Table]:
    """Algorithm 2 on the object with the pair, then the pull test and robustness."""
    return evaluation.plan_tables(fingertips_path, obj, pair, params, run_id)
