"""Report and artifact tasks: what a reviewer sees in the Prefect UI."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import task
from prefect.artifacts import create_link_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE

from tasks.persist import IO


@task(name="build-report", **IO)
def build_report(run_dir: Path) -> Path:
    """The run's report.html and the runs index beside it."""
    from reports import build_index
    from reports import build_report as build

    path = build(run_dir)
    build_index(Path(run_dir).parent)
    return path


@task(name="publish-table", task_run_name="publish-{key}", cache_policy=NO_CACHE)
def publish_table(key: str, rows: list[dict[str, Any]], description: str) -> str:
    """A table artifact (``key``: lowercase letters, digits, dashes)."""
    return str(create_table_artifact(key=key, table=rows, description=description))


@task(name="publish-report", cache_policy=NO_CACHE)
def publish_report(report: Path, run_id: str) -> str:
    """A link artifact to the run's HTML report."""
    return str(create_link_artifact(key="report", link=Path(report).resolve().as_uri(),
                                    link_text=f"tipforge report {run_id}",
                                    description=f"HTML report of run {run_id}"))
