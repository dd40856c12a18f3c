"""Scheduled runs: the ``pipeline`` and ``evaluate`` deployments, served by this process
against a running Prefect server (``tipforge serve``)."""

from __future__ import annotations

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
    if evaluate_cron and not evaluate_run_dir:
        raise TipforgeError("a schedule for the evaluate deployment needs the run whose designs "
                         "it evaluates (--evaluate-run-dir)")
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


def serve_deployments(**kwargs: object) -> None:
    """Serve the deployments until interrupted (Ctrl-C)."""
    serve(*deployments(**kwargs))  # type: ignore[arg-type]
