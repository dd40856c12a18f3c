"""Scheduled runs: the ``pipeline`` and ``evaluate`` deployments, served by this process
against a running Prefect server (``tipforge serve``)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import serve

from flows.evaluate import evaluate
from flows.pipeline import pipeline
from tipforge.errors import TipforgeError

#: Deployment names: runs are started with ``prefect deployment run pipeline/tipforge``.
DEPLOYMENT = "tipforge"


def deployments(cron: str = "0 2 * * *", evaluate_cron: str | None = None,
                config: dict[str, Any] | None = None, runs_root: str = "runs",
                evaluate_run_dir: str | None = None) -> list:
    """The two deployments, each with ``config`` (a run configuration's mapping,
    :mod:`tipforge.app.run_config`) as its default parameter. ``pipeline`` runs on ``cron``
    (default 02:00 every night: after a working day's catalog edits, done before the next);
    ``evaluate`` re-plans a run's designs on demand (its ``run_dir`` parameter) or, with
    ``evaluate_run_dir``, on ``evaluate_cron``."""
    check_options(cron, evaluate_cron, evaluate_run_dir)
    return [
        pipeline.to_deployment(
            name=DEPLOYMENT, cron=cron,
            parameters={"config": config, "runs_root": runs_root},
            description="Design fingertips, evaluate them against flat ones, build the report.",
            tags=["tipforge"]),
        evaluate.to_deployment(
            name=DEPLOYMENT, cron=evaluate_cron,
            parameters={"config": config,
                        **({"run_dir": evaluate_run_dir} if evaluate_run_dir else {})},
            description="Plan and score the benchmark with the fingertips of run_dir.",
            tags=["tipforge"]),
    ]


def check_schedule(option: str, cron: str | None) -> None:
    """A cron schedule Prefect accepts (its ``CronSchedule``: five fields, no random or hashed
    ones), else one line naming the option and the value."""
    if cron is None:
        return
    from prefect.client.schemas.schedules import CronSchedule
    from pydantic import ValidationError

    try:
        CronSchedule(cron=cron)
    except ValidationError as exc:
        why = str(exc.errors()[0].get("msg", "not a cron schedule")).removeprefix("Value error, ")
        raise TipforgeError(f"{option}: expected a cron schedule of five fields such as "
                            f"'0 2 * * *', got {cron[:80]!r} ({why[:120]})") from None


def check_options(cron: str, evaluate_cron: str | None, evaluate_run_dir: str | None) -> None:
    """The served deployments' options, checked before the server is asked anything: both
    schedules, and the run whose designs a scheduled evaluate re-plans (a run directory with
    its fingertip designs)."""
    from tipforge.app import store

    check_schedule("--cron", cron)
    check_schedule("--evaluate-cron", evaluate_cron)
    if evaluate_cron and not evaluate_run_dir:
        raise TipforgeError("a schedule for the evaluate deployment needs the run whose designs "
                            "it evaluates (--evaluate-run-dir)")
    if evaluate_run_dir is not None:
        designs = Path(evaluate_run_dir) / "fingertips.parquet"
        if not designs.is_file():
            raise TipforgeError(f"--evaluate-run-dir {evaluate_run_dir}: expected a run "
                                f"directory with fingertip designs, but {designs} is not there")
        store.read_table_at(designs, "fingertips")


def serve_deployments(**kwargs: object) -> None:
    """Serve the deployments until interrupted (Ctrl-C)."""
    serve(*deployments(**kwargs))  # type: ignore[arg-type]
