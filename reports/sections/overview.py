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
from tipforge.runview import benchmark_counts, evaluated_benchmark


def section(page: Page, manifest: dict[str, Any], plans: pd.DataFrame | None,
             fingertips: pd.DataFrame | None) -> None:
    page.h2("Run summary", "summary")
    _benchmarks(page, manifest)
    rows = []
    for k, stage in enumerate(manifest.get("stages", [])):
        cats = stage.get("catalogs") or {"": {}}
        seconds = sum(v for v in (stage.get("timings_s") or {}).values()
                      if isinstance(v, int | float))
        for role, v in cats.items():
            rows.append({"#": k + 1, "stage": stage.get("stage"), "status": stage.get("status"),
                         "started": stage.get("started"), "seconds": round(seconds, 1),
                         "read": role, "name": v.get("name"), "file": v.get("path"),
                         "sha256": str(v.get("sha256", ""))[:16]})
    if not rows:  # runs recorded before stages were
        rows = [{"read": k, "name": v.get("name"), "file": v.get("path"),
                 "sha256": str(v.get("sha256", ""))[:16]}
                for k, v in manifest.get("catalogs", {}).items()]
    params = manifest.get("parameters", {})
    # the report's own build time is recorded after it is written: not part of the page
    timings = {k: v for k, v in manifest.get("timings_s", {}).items() if k != "report"}
    versions = manifest.get("versions", {})
    boxes = [html_table(pd.DataFrame(rows), "what each stage read, in order"),
             html_table(pd.DataFrame([{"stage": k, "seconds": v} for k, v in timings.items()]),
                         "timings"),
             html_table(pd.DataFrame([{"package": k, "version": v} for k, v in versions.items()]
                                      + [{"package": "git revision",
                                          "version": manifest.get("git_revision")}]),
                         "versions")]
    for group, values in params.items():
        flat_params = pd.json_normalize(values, sep=".").T.reset_index()
        flat_params.columns = ["parameter", "value"]
        boxes.append(html_table(flat_params, f"{group} parameters and seeds"))
    page.parts.append('<div class="cols">' + "".join(f"<div>{b}</div>" for b in boxes)
                      + "</div>")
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


def _benchmarks(page: Page, manifest: dict[str, Any]) -> None:
    """Which of the run's evaluations the page shows, where it holds several."""
    counts = benchmark_counts(page.run_dir)
    if len(counts) < 2:
        return
    shown = evaluated_benchmark(manifest)
    others = ", ".join(f"{name or 'an earlier one'} ({n} plans)"
                       for name, n in counts.items() if name != shown)
    page.p(f"This run was evaluated on several benchmark catalogs; the page shows the last, "
           f"{shown} ({counts.get(shown or '', 0)} plans). Its tables keep the others' rows "
           f"too (column benchmark): {others}; DuckDB or pandas read them, and `tipforge "
           f"recommend RUN --benchmark F` recommends for one of them.", "benchmarks")
