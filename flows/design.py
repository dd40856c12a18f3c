"""The ``design`` flow: training contact areas → difference matrix → contact primitives (one
clustering per K, the elbow) → one SQP fingertip per primitive → printable solids, recorded in
the run's manifest and shown in its report."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow
from prefect.futures import as_completed, wait

from flows import progress
from flows.stage import recorded_steps, report
from tasks import design as t
from tasks import persist
from tasks import report as r
from tipforge import designing
from tipforge.catalog import shipped_catalog
from tipforge.run_config import RunConfig, run_config


def design_steps(run: Path, training: str, params: designing.DesignParams) -> dict[str, Path]:
    """The design stage's tasks, wired: returns the paths of the tables it wrote."""
    objects = t.training_objects.submit(training, params).result()
    # the areas and clusterings do not depend on K or the hops: one K sweep computes them once
    upstream = params.upstream()
    areas = {t.contact_areas.submit(obj, upstream): obj.name for obj in objects}
    for done, fut in enumerate(as_completed(list(areas)), start=1):
        progress.step("contact areas", done, len(areas), areas[fut])
    areas_path, n = persist.merge_areas.submit(run, [f.result() for f in areas]).result()

    blocks = [t.difference_block.submit(areas_path, a, b)
              for a, b in designing.difference_blocks(n)]
    differences_path = persist.merge_differences.submit(run, [b.result() for b in blocks],
                                                        n).result()
    progress.step("difference matrix", 1, 1, f"{n} × {n}")

    clusterings = [t.cluster.submit(differences_path, n, kk, upstream)
                   for kk in designing.k_range(n, params)]
    for done, _ in enumerate(as_completed(clusterings), start=1):
        progress.step("clustering", done, len(clusterings))
    chosen = t.primitives.submit(areas_path, differences_path, [c.result() for c in clusterings],
                                 params).result()
    paths, prims = persist.write_primitives.submit(run, chosen).result()

    tips = [t.design_fingertip.submit(areas_path, paths["primitives"], c, params)
            for c in prims] + [t.flat_fingertip.submit(params)]
    for done, _ in enumerate(as_completed(tips), start=1):
        progress.step("fingertips", done, len(tips))
    tables, names = persist.merge_fingertips.submit(run, [f.result() for f in tips]).result()
    paths.update(tables)
    exports = [persist.export_fingertip.submit(run, name, paths["fingertips"]) for name in names]
    wait(exports)
    for fut in exports:
        fut.result()
    r.design_summary.submit(run).result()
    return {"contact_areas": areas_path, "differences": differences_path, **paths}


def run_design(run: Path, config: RunConfig, final: bool) -> dict[str, Path]:
    """The design stage of ``config`` recorded in the manifest: begun, its steps, ended (failed
    with the first error if a step raised; the run ends with it when ``final``)."""
    training = config.training or str(shipped_catalog("training"))
    params = config.design_params()
    persist.begin_stage.submit(run, "design", params.as_dict(), {"training": training},
                               params.seed,
                               config=config.resolved(training).as_mapping()).result()
    paths, seconds = recorded_steps(run, "design", design_steps, run, training, params)
    persist.end_stage.submit(run, "design", "completed", "", {"design": seconds},
                             final).result()
    return paths


@flow(name="design", log_prints=True)
def design(config: dict[str, Any] | None = None, run_dir: str | None = None,
           runs_root: str = "runs") -> dict[str, Any]:
    """Design fingertips as ``config`` says (a run configuration, the shape of a ``--config``
    file: :mod:`tipforge.run_config`; its training catalog, default shipped) into ``run_dir``
    (default: a new directory under ``runs_root``), record it and build the report."""
    cfg = run_config(config, "the design flow's config")
    run = Path(run_dir) if run_dir else persist.reserve_run.submit(runs_root).result()
    paths = run_design(run, cfg, final=True)
    return {"run_dir": run, "report": report(run, publish=False), **paths}
