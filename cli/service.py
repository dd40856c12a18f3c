"""``tipforge serve``: the pipeline and evaluate deployments served against a running Prefect
server, each with the run configuration of its options as its parameters."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from cli.app import app
from cli.options import Benchmark, Config, Training, Verbose, command_config
from cli.policy import command
from cli.session import prefect_environment
from tipforge.catalog import shipped_catalog
from tipforge.errors import TipforgeError


@app.command()
def serve(
    ctx: typer.Context,
    cron: Annotated[str, typer.Option(
        help="Schedule of the pipeline deployment (cron, server time zone UTC)")] = "0 2 * * *",
    evaluate_cron: Annotated[str | None, typer.Option(
        help="Schedule of the evaluate deployment (default: none, run on demand)")] = None,
    evaluate_run_dir: Annotated[Path | None, typer.Option(
        help="Run whose designs the scheduled evaluate deployment re-plans")] = None,
    config: Config = None,
    training: Training = None,
    benchmark: Benchmark = None,
    runs_root: Annotated[str, typer.Option(
        help="Where scheduled runs write: a path or a file:// URL")] = "runs",
    verbose: Verbose = False,
) -> None:
    """Serve the pipeline and evaluate deployments against a running Prefect server.

    Start the server first (`make server`, bound to 127.0.0.1) and export
    PREFECT_API_URL=http://127.0.0.1:4200/api. Runs: `prefect deployment run pipeline/tipforge`;
    a run's whole configuration is its ``config`` parameter (`--params '{"config": {...}}'`,
    the shape of a ``--config`` file, replaces the served one whole).
    """
    with command():
        prefect_environment(verbose)
        from flows.serve import check_options

        run_dir = str(evaluate_run_dir.resolve()) if evaluate_run_dir else None
        check_options(cron, evaluate_cron, run_dir)  # bad options first, before the server
        if not os.environ.get("PREFECT_API_URL"):
            raise TipforgeError("tipforge serve needs a running Prefect server: start one with "
                                "`make server` and export PREFECT_API_URL=http://127.0.0.1:4200"
                                "/api")
        from flows.runtime import check_api_reachable
        from flows.serve import serve_deployments

        check_api_reachable()

        cfg = command_config(ctx, config, {"training": "training", "benchmark": "benchmark"})
        cfg = replace(cfg, training=str(Path(cfg.training or shipped_catalog("training"))
                                        .resolve()),
                      benchmark=str(Path(cfg.benchmark or shipped_catalog("benchmark"))
                                    .resolve()))
        root = str(Path(runs_root).resolve()) if "://" not in runs_root else runs_root
        serve_deployments(cron=cron, evaluate_cron=evaluate_cron,
                          evaluate_run_dir=run_dir,
                          config=cfg.as_mapping(), runs_root=root)
