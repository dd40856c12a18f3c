"""The ``tipforge`` command line.

``import tipforge`` never loads Prefect: commands that run flows import them inside the command.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.defaults import DEFAULT_SEED, SAMPLING_DENSITY
from tipforge.errors import TipforgeError

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Design robot fingertips on contact primitives and plan grasps on them.")
catalog_app = typer.Typer(no_args_is_help=True, help="Catalog files: check them.")
app.add_typer(catalog_app, name="catalog")


def _fail(exc: BaseException) -> None:
    typer.echo(f"tipforge: error: {exc}", err=True)
    raise typer.Exit(code=2)


@app.command()
def run(
    training: Annotated[Path | None, typer.Option(help="Training catalog (default: shipped)")]
    = None,
    benchmark: Annotated[Path | None, typer.Option(help="Benchmark catalog (default: shipped)")]
    = None,
    runs_root: Annotated[Path, typer.Option(help="Where run directories are created")]
    = Path("runs"),
    seed: Annotated[int, typer.Option(help="Seed of all sampling")] = DEFAULT_SEED,
    density: Annotated[float, typer.Option(help="Surface samples per m²")] = SAMPLING_DENSITY,
    k: Annotated[int | None, typer.Option(help="Fix the number of primitives (default: elbow)")]
    = None,
) -> None:
    """Run the pipeline on the shipped catalogs and print where its output is.

    Stages that exist: training contact areas (eq. 1-2) and their difference matrix (eq. 3).
    """
    from tipforge import stages, store

    try:
        cat = load_catalog(training or shipped_catalog("training"))
        params = stages.DesignParams(density=density, seed=seed, k=k)
        run_dir = stages.new_run_dir(runs_root)
        timings: dict[str, float] = {}
        objects = [o for o in cat.objects if o.grasps]
        done = [0]

        def progress(name: str) -> None:
            done[0] += 1
            typer.echo(f"  contact areas: {name} ({done[0]}/{len(objects)})")

        typer.echo(f"tipforge run → {run_dir}")
        areas_path = stages.timed(timings, "contact_areas", lambda: stages.extract_training_areas(
            cat, run_dir, params, progress))
        diff_path = stages.timed(timings, "differences",
                                 lambda: stages.compute_differences(run_dir))
        prim_path = stages.timed(timings, "clustering",
                                 lambda: stages.cluster_primitives(run_dir, params))
        tips_path = stages.timed(timings, "fingertips",
                                 lambda: stages.design_fingertips(run_dir, params))
        bench = load_catalog(benchmark or shipped_catalog("benchmark"))
        eval_params = stages.EvaluateParams(seed=seed)

        def plan_progress(msg: str) -> None:
            typer.echo(f"  plan: {msg}")

        plans_path = stages.timed(timings, "evaluate", lambda: stages.evaluate(
            run_dir, bench, eval_params, plan_progress))
        missing: list[str] = []
        store.write_manifest(run_dir, stages.manifest(
            {"training": cat, "benchmark": bench},
            {"design": params.as_dict(), "evaluate": eval_params.as_dict()}, timings, missing))
        n = store.read_table(run_dir, "contact_areas").num_rows
        typer.echo(f"  {n} contact areas: {areas_path}")
        typer.echo(f"  difference matrix ({n} × {n}): {diff_path}")
        elbow_rows = store.read_table(run_dir, "elbow").to_pylist()
        chosen = next(r for r in elbow_rows if r["chosen"])
        typer.echo(f"  contact primitives: K = {chosen['k']} by the elbow of W(K) "
                   f"({'proven optimal' if chosen['optimal'] else chosen['status']}): "
                   f"{prim_path}")
        for r in store.read_table(run_dir, "fingertips").to_pylist():
            if r["primitive"] is not None:
                typer.echo(f"  fingertip {r['fingertip']}: {r['n_areas']} areas, eq. 10 "
                           f"objective {r['objective']:.3g} m², {r['status']}")
        typer.echo(f"  fingertip designs: {tips_path}; printable STL/3MF in "
                   f"{run_dir / 'fingertips'}")
        plans = store.read_table(run_dir, "plans").to_pandas()
        ok = plans[plans.status == "ok"]
        typer.echo(f"  {len(plans)} plans ({len(ok)} feasible, "
                   f"{int((plans.status == 'failed').sum())} failed): {plans_path}")
        if len(ok):
            by_pair = ok.groupby("pair").rms_mm.mean().sort_values()
            typer.echo("  mean planner residual (RMS per finger, mm): " + ", ".join(
                f"{p} {v:.3f}" for p, v in by_pair.items()))
        summary = stages.stability_summary(run_dir)
        for line in summary:
            typer.echo(f"  {line}")
        report = stages.timed(timings, "report", lambda: _build_report(run_dir))
        store.write_manifest(run_dir, {**store.read_manifest(run_dir), "timings_s": timings})
        typer.echo(f"output: {run_dir}")
        typer.echo(f"report: {report}")
    except TipforgeError as exc:
        _fail(exc)


def _build_report(run_dir: Path) -> Path:
    from reports import build_index, build_report

    path = build_report(run_dir)
    build_index(run_dir.parent)
    return path


@app.command()
def report(
    run_dir: Annotated[Path, typer.Argument(help="A finished run directory (runs/<run-id>)")],
) -> None:
    """Build RUN_DIR/report.html from the run's tables (and the runs index beside it)."""
    try:
        if not (run_dir / "manifest.json").is_file():
            raise TipforgeError(f"{run_dir} is not a run directory (no manifest.json)")
        typer.echo(f"report: {_build_report(run_dir)}")
    except TipforgeError as exc:
        _fail(exc)


@catalog_app.command("check")
def catalog_check(
    paths: Annotated[list[Path] | None, typer.Argument(help="Catalog files (default: shipped)")]
    = None,
) -> None:
    """Validate catalog files and build every object's mesh."""
    from tipforge.shapes import build_mesh

    targets = paths or [shipped_catalog("training"), shipped_catalog("benchmark")]
    try:
        for path in targets:
            cat = load_catalog(path)
            for obj in cat.objects:
                mesh = build_mesh(obj)
                typer.echo(f"{cat.name}: {obj.name}: {len(mesh.faces)} faces, "
                           f"extents {[round(float(e), 4) for e in mesh.extents]} m, "
                           f"watertight={mesh.is_watertight}, grasps={len(obj.grasps)}")
            typer.echo(f"{path}: ok ({len(cat.objects)} objects)")
    except TipforgeError as exc:
        _fail(exc)


def main() -> None:
    """Entry point of the ``tipforge`` script."""
    app(prog_name="tipforge")


if __name__ == "__main__":
    main()
