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
from tipforge.app import designing, store
from tipforge.app.run_config import RunConfig, run_config
from tipforge.catalog import shipped_catalog


def design_steps(run: Path, training: str, params: designing.DesignParams) -> dict[str, Path]:
    """The design stage's tasks, wired, each passing tables to the next; the stage's tables
    are written once, when it ends: returns their paths."""
    objects = t.training_objects.submit(training, params).result()
    # the areas and clusterings do not depend on K or the hops: one K sweep computes them once
    upstream = params.upstream()
    areas = {t.contact_areas.submit(obj, upstream): obj.name for obj in objects}
    for done, fut in enumerate(as_completed(list(areas)), start=1):
        progress.step("contact areas", done, len(areas), areas[fut])
    area_table = t.merge_areas.submit([f.result() for f in areas]).result()
    n = area_table.num_rows

    blocks = [t.difference_block.submit(area_table, a, b)
              for a, b in designing.difference_blocks(n)]
    differences = t.merge_differences.submit([b.result() for b in blocks], n).result()
    progress.step("difference matrix", 1, 1, f"{n} × {n}")

    clusterings = [t.cluster.submit(differences, n, kk, upstream)
                   for kk in designing.k_range(n, params)]
    for done, _ in enumerate(as_completed(clusterings), start=1):
        progress.step("clustering", done, len(clusterings))
    chosen = t.primitives.submit(area_table, differences, [c.result() for c in clusterings],
                                 params).result()

    tips = [t.design_fingertip.submit(area_table, chosen["primitives"], c, params)
            for c in designing.primitives(chosen["primitives"])] + [t.flat_fingertip.submit(params)]
    for done, _ in enumerate(as_completed(tips), start=1):
        progress.step("fingertips", done, len(tips))
    designed = t.merge_fingertips.submit([f.result() for f in tips]).result()
    paths = persist.write_tables.submit(run, {"contact_areas": area_table,
                                              "differences": differences, **chosen,
                                              **designed}).result()
    exports = [persist.export_fingertip.submit(run, name, d)
               for name, d in store.designs_of(designed["fingertips"]).items()]
    wait(exports)
    for fut in exports:
        fut.result()
    r.design_summary.submit(run).result()
    return paths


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
    file: :mod:`tipforge.app.run_config`; its training catalog, default shipped) into ``run_dir``
    (default: a new directory under ``runs_root``), record it and build the report."""
    cfg = run_config(config, "the design flow's config")
    run = Path(run_dir) if run_dir else persist.reserve_run.submit(runs_root).result()
    paths = run_design(run, cfg, final=True)
    return {"run_dir": run, "report": report(run, publish=False), **paths}
