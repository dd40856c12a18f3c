"""The report's dataset table: every (object, pair), sortable, linked to its picture."""

from __future__ import annotations

import math
from html import escape
from typing import Any

import numpy as np
import pandas as pd

from reports import summary
from reports.page import (
    Page,
    fmt,
)
from tipforge.app import store
from tipforge.app.runview import RunView


def section(page: Page, view: RunView) -> None:
    """One sortable table of every (object, pair), and the per-pair statistics the command
    line prints (medians and means)."""
    plans = view.frame("plans")
    page.h2("Dataset: every object and pair", "dataset")
    if plans is None:
        page.missing("No grasp planning in this run: the plans table is missing.")
        return
    stats = pd.DataFrame(summary.evaluation_summary(view)["pairs"])
    page.table(stats, "Per pair over the feasible plans (the same figures as the command line)")
    table = plans[["object", "pair", "status", "feasible", "rms_mm", "opening", "clearance",
                   "seconds"]].copy()
    table["opening"] = table.opening * 1e3
    table["clearance"] = table.clearance * 1e3
    stab = view.frame("stability")
    if stab is not None and not stab.empty:
        force = summary.paper_break_force(stab).stack().rename("break force (N)")
        table = table.merge(force.reset_index(), on=["object", "pair"], how="left")
    rob = view.frame("robustness")
    if rob is not None and not rob.empty:
        table = table.merge(rob[["object", "pair", "success", "p5_force"]].rename(
            columns={"success": "robustness", "p5_force": "p5 force (N)"}),
            on=["object", "pair"], how="left")
    table = table.rename(columns={"rms_mm": "residual (mm)", "opening": "opening (mm)",
                                  "clearance": "clearance (mm)", "seconds": "seconds"})
    page.data("dataset", table, folded=False)  # the table below is the same numbers
    links = []
    for o, p, st in zip(table.object, table.pair, table.status, strict=True):
        name = f"{store.file_key(o)}__{store.file_key(p)}"
        links.append(f'<a href="#plan-{escape(name)}">picture</a>'
                     if st == "ok" and name in page.pictured else "")
    head = "".join(f'<th data-col="{i}">{escape(str(c))}</th>'
                   for i, c in enumerate([*table.columns, "picture"]))
    body = "".join(
        "<tr>" + "".join(f'<td data-v="{escape(_sort_value(v))}">{escape(fmt(v))}</td>'
                         for v in row) + f"<td>{link}</td></tr>"
        for row, link in zip(table.itertuples(index=False), links, strict=True))
    page.parts.append(f'<p>{len(table)} plans; click a column to sort.</p>'
                      f'<table class="data sortable" id="dataset-table"><thead><tr>{head}'
                      f"</tr></thead><tbody>{body}</tbody></table>")


def _sort_value(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return ""
    if isinstance(v, bool | np.bool_):
        return str(int(v))
    return str(v)
