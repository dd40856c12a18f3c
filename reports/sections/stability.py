"""The report's stability (Fig 13): break forces and robustness, designed against flat."""

from __future__ import annotations

from html import escape

import pandas as pd
import plotly.graph_objects as go

from reports import summary, svg
from reports.page import (
    Page,
)
from tipforge.app.runview import RunView
from tipforge.defaults import DYNAMOMETER_LIMIT

#: The paper's dynamometer limit as the page writes it ("30 N").
LIMIT = f"{DYNAMOMETER_LIMIT:g} N"


def section(page: Page, view: RunView) -> None:
    page.h2("Stability and robustness (Fig 13)", "stability")
    stab, rob = view.frame("stability"), view.frame("robustness")
    if stab is None or rob is None:
        page.missing("Not computed in this run: the stability and robustness tables are "
                     "missing, so there are no break forces to draw against the "
                     f"dynamometer's {LIMIT} limit.")
        return
    if stab.empty:
        page.missing("No feasible grasp in this run, so nothing was pull-tested.")
        return
    force = summary.paper_break_force(stab)
    objects, pairs = list(force.index), list(force.columns)
    fig = go.Figure([go.Bar(x=objects, y=force[p], name=p) for p in pairs])
    fig.add_hline(y=DYNAMOMETER_LIMIT, line_dash="dash", line_color="black",
                  annotation_text=f"dynamometer limit {LIMIT}")
    fig.update_layout(barmode="group", title="Break force of the planned grasps: minimum over "
                      "±X^F, ±Z^F (model, uncapped)", yaxis_title="N", height=420)
    page.figure(fig, "break_force", force.reset_index(),
                "The model's pull test (tipforge.stability): soft Winkler pads, Coulomb "
                "friction with elastic stick, a force-controlled gripper.")
    page.write_svg("break_force", svg.grouped_bars(
        objects, {p: [None if pd.isna(v) else float(v) for v in force[p]] for p in pairs},
        "Break force (min over ±X, ±Z, uncapped)", "N", hline=DYNAMOMETER_LIMIT))
    capped = force.clip(upper=DYNAMOMETER_LIMIT)
    fig = go.Figure([go.Bar(x=objects, y=capped[p], name=p) for p in pairs])
    fig.update_layout(barmode="group", title="Fig 13 the paper's way: break force as its "
                      f"dynamometer records it (minimum over ±X^F, ±Z^F, capped at {LIMIT})",
                      yaxis_title="N", yaxis_range=[0, DYNAMOMETER_LIMIT * 1.05], height=400)
    page.figure(fig, "break_force_paper", capped.reset_index(),
                f"A grasp the dynamometer cannot break reads {LIMIT}; the paper explains forces "
                "above it by caging.")
    page.write_svg("break_force_paper", svg.grouped_bars(
        objects, {p: [None if pd.isna(v) else float(v) for v in capped[p]] for p in pairs},
        f"Fig 13: break force (min over ±X, ±Z, capped at {LIMIT})", "N"))
    p5 = rob.pivot_table(index="object", columns="pair", values="p5_force")
    fig = go.Figure([go.Bar(x=list(p5.index), y=p5[p], name=p) for p in p5.columns])
    pull = float(rob.pull.iloc[0])
    fig.add_hline(y=pull, line_dash="dot", line_color="black",
                  annotation_text=f"stated pull {pull:g} N")
    fig.update_layout(barmode="group", title="Robustness: 5th-percentile break force under "
                      "positioning and friction errors (same errors for every pair)",
                      yaxis_title="N", height=380)
    page.figure(fig, "robustness", rob, "The probability of still resisting the stated pull "
                "is the success column of the numbers.")
    lines = summary.stability_summary(view)
    page.parts.append("<ul>" + "".join(f"<li>{escape(x)}</li>" for x in lines) + "</ul>")
