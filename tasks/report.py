"""Report and artifact tasks: what a reviewer sees in the Prefect UI and the browser."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import get_run_logger, task
from prefect.artifacts import create_link_artifact, create_table_artifact
from prefect.cache_policies import NO_CACHE

from tasks.persist import IO


@task(name="build-report", **IO)
def build_report(run_dir: Path) -> Path:
    """The run's report.html and the runs index beside it."""
    from reports import build_index
    from reports import build_report as build
    from reports.build import ForeignIndexError

    path = build(run_dir)
    try:
        build_index(Path(run_dir).parent)
    except ForeignIndexError as exc:  # the report stands; the other file is kept
        get_run_logger().warning(f"runs index not written: {exc}")
    return path


@task(name="design-summary", cache_policy=NO_CACHE)
def design_summary(run_dir: Path) -> list[dict[str, Any]]:
    """Per fingertip: its areas and residuals, designed against flat (a table artifact)."""
    from reports.summary import design_summary as summary
    from tipforge.app.runview import RunView

    rows = summary(RunView.load(run_dir))
    create_table_artifact(key="design-residuals", table=rows, description=(
        f"Design residuals of {Path(run_dir).name}: RMS height error per fingertip on its "
        f"primitive's training areas, designed vs flat (mm)"))
    return rows


@task(name="evaluation-summary", cache_policy=NO_CACHE)
def evaluation_summary(run_dir: Path) -> dict[str, Any]:
    """The run's plans counted, per pair, and the designed pairs against flat (artifacts)."""
    from reports.summary import evaluation_summary as summary
    from reports.summary import stability_wins
    from tipforge.app.runview import RunView

    view = RunView.load(run_dir)
    result = summary(view)
    name = Path(run_dir).name
    create_table_artifact(key="residual-summary", table=result["pairs"], description=(
        f"Planner residuals of {name} per fingertip pair (RMS height error per finger, mm, "
        f"median and mean, and the best-fitting executable grasp's) and break force (N: the "
        f"least over the six directions, median and mean, and over the paper's ±X, ±Z)"))
    wins = stability_wins(view)
    if wins:
        create_table_artifact(key="stability-summary", table=wins, description=(
            f"Designed pairs against the flat pair in {name}: wins, ties (within max(1 N, "
            f"10 %)) and losses in break force, and robustness at the object's load by the "
            f"McNemar and Wilcoxon paired tests"))
    return result


@task(name="publish-report", cache_policy=NO_CACHE)
def publish_report(report: Path, run_id: str) -> str:
    """A link artifact to the run's HTML report."""
    return str(create_link_artifact(key="report", link=Path(report).resolve().as_uri(),
                                    link_text=f"tipforge report {run_id}",
                                    description=f"HTML report of run {run_id}"))


@task(name="physics-agreement", cache_policy=NO_CACHE)
def physics_agreement(run_dir: Path) -> dict[str, Any]:
    """How the model and MuJoCo agree over the run's ``physics_check`` (a table artifact)."""
    from reports.summary import physics_agreement as agreement
    from tipforge.app.runview import RunView

    result = agreement(RunView.load(run_dir))
    create_table_artifact(key="physics-agreement", table=[
        {"direction": d, **v} for d, v in result["directions"].items()], description=(
        f"Break force, quasi-static model against MuJoCo, in {Path(run_dir).name}: Spearman "
        f"rank correlation and median ratio per direction; designed beats flat agreed on "
        f"{result['beats_flat_agree']}"))
    return result
