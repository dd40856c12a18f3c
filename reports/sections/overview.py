"""The report's run summary: what each stage read, timings, versions, parameters, failures,
and which of the run's evaluations the page shows."""

from __future__ import annotations

from typing import Any

import pandas as pd

from reports import summary
from reports.page import (
    Page,
    html_table,
)
from tipforge.app.manifest import CatalogRecord, Manifest
from tipforge.app.runview import RunView, benchmark_counts


def section(page: Page, view: RunView) -> None:
    page.h2("Run summary", "summary")
    plans, fingertips = view.frame("plans"), view.frame("fingertips")
    _benchmarks(page, view)
    if view.manifest is not None:
        _record(page, view.manifest)
    _failures(page, plans, fingertips)


def _record(page: Page, manifest: Manifest) -> None:
    """What each stage read, the timings, the versions and the parameters."""
    rows = []
    for k, stage in enumerate(manifest.stages):
        read: dict[str, CatalogRecord | None] = {**stage.catalogs} or {"": None}
        for role, v in read.items():
            rows.append({"#": k + 1, "stage": stage.stage, "status": stage.status,
                         "started": stage.started, "seconds": round(stage.seconds, 1),
                         "read": role, "name": None if v is None else v.name,
                         "file": None if v is None else v.path,
                         "sha256": "" if v is None else (v.sha256 or "")[:16]})
    if not rows:  # runs recorded before stages were
        rows = [{"read": k, "name": v.name, "file": v.path, "sha256": (v.sha256 or "")[:16]}
                for k, v in manifest.catalogs.items()]
    # the report's own build time is recorded after it is written: not part of the page
    timings = {k: v for k, v in manifest.timings_s.items() if k != "report"}
    boxes = [html_table(pd.DataFrame(rows), "what each stage read, in order"),
             html_table(pd.DataFrame([{"stage": k, "seconds": v} for k, v in timings.items()]),
                        "timings"),
             html_table(pd.DataFrame([{"package": k, "version": v}
                                      for k, v in manifest.versions.items()]
                                     + [{"package": "git revision",
                                         "version": manifest.git_revision}]),
                        "versions")]
    for group, values in manifest.parameters.items():
        flat_params = pd.json_normalize(dict(values), sep=".").T.reset_index()
        flat_params.columns = ["parameter", "value"]
        boxes.append(html_table(flat_params, f"{group} parameters and seeds"))
    page.parts.append('<div class="cols">' + "".join(f"<div>{b}</div>" for b in boxes)
                      + "</div>")


def _failures(page: Page, plans: pd.DataFrame | None, fingertips: pd.DataFrame | None
              ) -> None:
    """The plans not made and the designs not converged, one row each."""
    page.parts.append('<h3 id="failures">Failures</h3>')
    fails: list[dict[str, Any]] = []
    if plans is not None:
        for r in plans[plans.status.isin(summary.FAILED_STATUSES)].itertuples():
            fails.append({"object": r.object, "stage": f"evaluate ({r.pair})",
                          "status": r.status, "message": r.message})
    if fingertips is not None:
        for r in fingertips[~fingertips.converged].itertuples():
            fails.append({"object": f"fingertip {r.fingertip}", "stage": "design",
                          "status": "not converged", "message": r.status})
    if fails:
        page.parts.append('<div id="failure-list">' + html_table(pd.DataFrame(fails))
                          + "</div>")
    else:
        page.parts.append('<div id="failure-list"><p>No failures.</p></div>')
    if plans is not None and (plans.status == "infeasible").any():
        inf = plans[plans.status == "infeasible"][["object", "pair"]]
        page.p(f"{len(inf)} plans found no candidate meeting eq. 11 (opening range and "
               "antipodal tolerance): " + ", ".join(f"{o} × {p}" for o, p in
                                                    inf.itertuples(index=False)) + ".")
    if plans is not None and (plans.status == "too large").any():
        big = plans[plans.status == "too large"].drop_duplicates("object")
        page.p(f"{len(big)} objects were not planned: " + "; ".join(
            f"{o}: {m}" for o, m in zip(big.object, big.message, strict=True)) + ".")


def _benchmarks(page: Page, view: RunView) -> None:
    """Which of the run's evaluations the page shows, where it holds several."""
    counts = benchmark_counts(view.run_dir)
    if len(counts) < 2:
        return
    shown = view.benchmark
    others = ", ".join(f"{name or 'an earlier one'} ({n} plans)"
                       for name, n in counts.items() if name != shown)
    page.p(f"This run was evaluated on several benchmark catalogs; the page shows the last, "
           f"{shown} ({counts.get(shown or '', 0)} plans). Its tables keep the others' rows "
           f"too (column benchmark): {others}; DuckDB or pandas read them, and `tipforge "
           f"recommend RUN --benchmark F` recommends for one of them.", "benchmarks")
