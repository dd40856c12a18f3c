"""The ``evaluate`` flow: one grasp plan per (benchmark object, fingertip pair), the flat pair
always included, each persisted as soon as it finishes; then the run's plan tables, the
evaluation recorded in the manifest (catalog, gripper, parameters, timings, outcome), the
recommendation of which pairs to mount and designs to print (flows.recommend), and the
report rebuilt, from the command line and a served deployment alike."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow, get_run_logger
from prefect.futures import as_completed
from prefect.states import Completed, Failed, State

from flows import progress
from flows.recommend import run_recommend
from flows.stage import recorded_steps, report
from tasks import evaluate as t
from tasks import persist
from tasks import report as r
from tipforge.app import evaluation, plan_parts
from tipforge.app.run_config import RunConfig, merged, run_config
from tipforge.coverage import LoadRule
from tipforge.defaults import DEFAULT_MOUNTS
from tipforge.errors import TipforgeError


def evaluate_steps(run: Path, benchmark: str, params: evaluation.EvaluateParams
                   ) -> dict[str, Any]:
    """The evaluate stage's tasks, wired: returns the evaluation's summary."""
    designs = persist.read_designs.submit(run).result()
    name, jobs = t.jobs.submit(benchmark, list(designs), params).result()
    # one task per object: its mesh built once for all its pairs, and a few task runs for the
    # API to record instead of one per plan
    futures = {t.plan_object.submit(designs, obj, pairs, params, run_id=run.name):
               (obj, pairs) for obj, pairs in evaluation.object_jobs(jobs)}
    done = 0
    for fut in as_completed(list(futures)):
        obj, pairs = futures[fut]
        outcomes: Any = fut.result(raise_on_failure=False)  # data of a Failed state too
        for i, pair in enumerate(pairs):
            outcome = outcomes if isinstance(outcomes, BaseException) else outcomes[i]
            # called, not submitted: the part is written now, in the flow's thread, instead
            # of queueing behind every plan still waiting for the task runner's workers
            message = persist.write_plan(run, obj, pair, outcome, params, run.name, name)
            done += 1
            progress.step("plans", done, len(jobs), message)
    keys = [plan_parts.part_key(obj.name, evaluation.pair_name(*pair), name)
            for obj, pair in jobs]
    persist.merge_plans.submit(run, keys, name).result()
    return r.evaluation_summary.submit(run).result()


def run_evaluate(run: Path, config: RunConfig) -> State[dict[str, Any]]:
    """The evaluate stage of ``config`` recorded in the manifest; ends Completed when every
    plan was made (feasible or not), Failed with the count and the first reason when some
    object could not be planned."""
    e = config.evaluate
    path, gripper = t.inputs.submit(config.benchmark, e.planner, e.gripper).result()
    params = config.evaluate_params(gripper)
    persist.name_unnamed_rows.submit(run).result()  # before this evaluation is recorded
    persist.begin_stage.submit(run, "evaluate", params.as_dict(),
                               {"benchmark": path, "gripper": gripper}, params.seed,
                               config=config.resolved(benchmark=path).as_mapping()).result()
    summary, seconds = recorded_steps(run, "evaluate", evaluate_steps, run, path, params)
    status = "failed" if summary["failed"] else "completed"
    persist.end_stage.submit(run, "evaluate", status, summary["failure"],
                             {"evaluate": seconds}).result()
    # which pair to mount and which designs to print, under the default load and budgets: a
    # stage of its own, whose failure (recorded there) leaves the plans and their outcome
    try:
        run_recommend(run, path, LoadRule(), DEFAULT_MOUNTS, None)
    except TipforgeError as exc:
        get_run_logger().warning(f"recommendation not made: {exc}")
    if summary["failed"]:
        return Failed(message=summary["failure"], data=summary)
    return Completed(message=f"{summary['plans']} plans", data=summary)


@flow(name="evaluate", log_prints=True)
def evaluate(run_dir: str, config: dict[str, Any] | None = None,
             overrides: dict[str, Any] | None = None) -> State[dict[str, Any]]:
    """Plan and score every (object, pair) of the benchmark with the fingertips of
    ``run_dir`` as ``config`` says (a run configuration, the shape of a ``--config`` file:
    :mod:`tipforge.app.run_config`; its benchmark catalog, default shipped, and its evaluate
    settings) with ``overrides`` over it (any part of that shape: one run's changes to a
    deployment's configuration), record the evaluation and rebuild the report."""
    run = Path(run_dir)
    state = run_evaluate(run, run_config(merged(config, overrides),
                                         "the evaluate flow's config"))
    report(run)
    return state
