"""The ``design`` flow: training contact areas → difference matrix → contact primitives (one
clustering per K, the elbow) → one SQP fingertip per primitive → printable solids."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from prefect import flow
from prefect.futures import as_completed, wait

from flows import progress
from tasks import design as t
from tasks import persist
from tasks.report import publish_table
from tipforge import stages, store
from tipforge.catalog import load_catalog
from tipforge.defaults import DEFAULT_SEED, SAMPLING_DENSITY


@flow(name="design", log_prints=True)
def design(training: str, run_dir: str, seed: int = DEFAULT_SEED,
           density: float = SAMPLING_DENSITY, k: int | None = None, k_max: int = 8,
           clustering: str = "exact") -> dict[str, Any]:
    """Design fingertips from the training catalog into ``run_dir``; returns the table paths."""
    run = Path(run_dir)
    params = stages.DesignParams(density=density, seed=seed, k=k, k_max=k_max,
                                 clustering=clustering)
    objects = stages.training_objects(load_catalog(training))
    areas = {t.contact_areas.submit(obj, params): obj.name for obj in objects}
    for done, fut in enumerate(as_completed(list(areas)), start=1):
        progress.step("contact areas", done, len(areas), areas[fut])
    areas_path = persist.merge_areas.submit(run, [f.result() for f in areas]).result()
    n = store.row_count(areas_path)

    blocks = [t.difference_block.submit(areas_path, a, b)
              for a, b in stages.difference_blocks(n)]
    differences_path = persist.merge_differences.submit(run, [b.result() for b in blocks],
                                                        n).result()
    progress.step("difference matrix", 1, 1, f"{n} × {n}")

    clusterings = [t.cluster.submit(differences_path, n, kk, params)
                   for kk in stages.k_range(n, params)]
    for done, _ in enumerate(as_completed(clusterings), start=1):
        progress.step("clustering", done, len(clusterings))
    chosen = t.primitives.submit(areas_path, differences_path, [c.result() for c in clusterings],
                                 params).result()
    paths = persist.write_tables.submit(run, chosen).result()

    prims = stages.primitives(paths["primitives"])
    tips = [t.design_fingertip.submit(areas_path, paths["primitives"], c, params)
            for c in prims] + [t.flat_fingertip.submit(params)]
    for done, _ in enumerate(as_completed(tips), start=1):
        progress.step("fingertips", done, len(tips))
    paths.update(persist.merge_fingertips.submit(run, [f.result() for f in tips]).result())
    exports = [persist.export_fingertip.submit(run, name, paths["fingertips"])
               for name in stages.fingertip_names(paths["fingertips"])]
    wait(exports)
    for fut in exports:
        fut.result()
    publish_table.submit("design-residuals", stages.design_summary(run),
                         f"Design residuals of {run.name}: RMS height error per fingertip on its "
                         f"primitive's training areas, designed vs flat (mm)").result()
    return {"contact_areas": areas_path, "differences": differences_path, **paths}
