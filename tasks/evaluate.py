"""Tasks of the evaluate stage: the jobs, and every grasp plan of one object, one task per
object (:mod:`tipforge.app.evaluation`)."""

from __future__ import annotations

from prefect import State, task
from prefect.cache_policies import NO_CACHE
from prefect.states import Failed

from tasks.caching import COMPUTE
from tipforge.app import evaluation
from tipforge.catalog import CatalogObject, load_catalog
from tipforge.fingertip import Design


@task(name="evaluation-inputs", cache_policy=NO_CACHE)
def inputs(benchmark: str | None, planner: str, gripper: str | None) -> tuple[str, str | None]:
    """The benchmark catalog and gripper file an evaluation reads
    (:func:`tipforge.app.evaluation.inputs`)."""
    return evaluation.inputs(benchmark, planner, gripper)


@task(name="evaluation-jobs", cache_policy=NO_CACHE)
def jobs(benchmark: str, fingertips: list[str], params: evaluation.EvaluateParams
         ) -> tuple[str, list[tuple[CatalogObject, tuple[str, str]]]]:
    """The benchmark catalog's name, and every (object, pair) of it to plan with the run's
    fingertips (their names)."""
    catalog = load_catalog(benchmark)
    return catalog.name, evaluation.evaluation_jobs(catalog, fingertips, params)


@task(name="plan-object", task_run_name="plan-{obj.name}", **COMPUTE)
def plan_object(designs: dict[str, Design], obj: CatalogObject, pairs: list[tuple[str, str]],
                params: evaluation.EvaluateParams, run_id: str = ""
                ) -> list[evaluation.PlanOutcome] | State[list[evaluation.PlanOutcome]]:
    """Algorithm 2 on the object with every pair, each grasp scored by the pull test and
    robustness (:func:`tipforge.app.evaluation.object_plans`: the object's mesh built once). An
    object with a plan that failed or erred ends Failed with every outcome as its data: not
    cached, so the next run tries it again."""
    outcomes = evaluation.object_plans(designs, obj, pairs, params, run_id)
    failed = [o for o in outcomes if o.tables is None]
    if failed:
        return Failed(message=f"{len(failed)} of {len(outcomes)} plans of {obj.name!r} not "
                              f"made; first: {failed[0].reason}"[:500], data=outcomes)
    return outcomes
