"""The task of the evaluate flow: one grasp plan per (object, fingertip pair)."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
from prefect import task

from tasks.caching import COMPUTE
from tipforge import stages
from tipforge.catalog import CatalogObject


@task(name="plan-grasp", task_run_name="plan-{obj.name}-{pair[0]}-{pair[1]}", **COMPUTE)
def plan_grasp(fingertips_path: Path, obj: CatalogObject, pair: tuple[str, str],
               params: stages.EvaluateParams, run_id: str = "") -> dict[str, pa.Table]:
    """Algorithm 2 on the object with the pair, then the pull test and robustness."""
    return stages.plan_tables(fingertips_path, obj, pair, params, run_id)
