"""The report's recommendation section: which pairs to mount and which designs to print
(``coverage`` and ``recommendation`` tables, :mod:`tipforge.recommendation`), the coverage
curve against the budget, exact beside greedy, the objects no choice holds linked to their
pictures, and per object its best pair, margin and runner-up."""

from __future__ import annotations

from html import escape
from typing import Any

import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from reports import summary, svg
from tipforge.app import store
from tipforge.app.runview import RunView


def section(page: Any, view: RunView) -> None:
    """Append the section to ``page`` (the report's page kit); nothing before an evaluation
    has made the tables."""
    coverage, recommendation = view.frame("coverage"), view.frame("recommendation")
    if coverage is None or recommendation is None:
        return
    page.h2("Which pairs to mount, which designs to print", "recommendation")
    page.p("An object is held by a pair when its plan is feasible, free of the gripper's "
           "bodies, at rest under the pads, and breaks only above the load in every paper "
           "direction (±X, ±Z). The exact answer is an integer program (HiGHS), the most "
           "objects first, then the most margin (log₂ of the least break force over the load, "
           "summed); the greedy answer adds the pair (or design) that gains most, one at a "
           "time. `tipforge recommend RUN --mounts M --print N --load L` asks again.")
    lines = summary.recommendation_lines(view)
    page.parts.append("<pre>" + escape("\n".join(lines)) + "</pre>")
    _curve(page, recommendation)
    _uncovered(page, recommendation)
    page.table(best_pairs(coverage), "Per object: the pair that holds it with the most margin "
               "(least break force over the load), and the runner-up; where no pair holds it, "
               "why its strongest pair does not")


def _curve(page: Any, rec: pd.DataFrame) -> None:
    curve = rec[~rec.asked]
    fig = make_subplots(rows=1, cols=2, subplot_titles=(
        "pairs mounted (every design printed)", "designs printed (flat free)"))
    for col, (question, budget) in enumerate((("mounts", "mounts"), ("prints", "prints")),
                                             start=1):
        for j, method in enumerate(("exact", "greedy")):
            g = curve[(curve.question == question) & (curve.method == method)]
            fig.add_trace(go.Scatter(
                x=g[budget].astype(int), y=g.covered, mode="lines+markers", name=method,
                legendgroup=method, showlegend=col == 1,
                line={"color": svg.PALETTE[j], "dash": "solid" if j == 0 else "dot"},
                text=[", ".join(p) for p in g.pairs],
                hovertemplate="%{x}: %{y} objects<br>%{text}<extra></extra>"), row=1, col=col)
        fig.update_xaxes(title_text=budget, dtick=1, row=1, col=col)
    fig.update_yaxes(title_text="objects held", row=1, col=1)
    fig.update_layout(title="Objects held against the budget: exact and greedy", height=380)
    data = curve[["question", "mounts", "prints", "method", "covered", "objects", "pairs",
                  "designs", "optimal"]].reset_index(drop=True)
    page.figure(fig, "coverage_curve", data, "Coverage only (the curve does not rank by "
                "margin); the asked budgets are ranked by margin too, above.")


def _uncovered(page: Any, rec: pd.DataFrame) -> None:
    asked = rec[rec.asked & (rec.method == "exact")]
    for row in asked.to_dict("records"):
        if not len(row["uncovered"]):
            continue
        budget = (f"{int(row['mounts'])} pair(s) mounted" if row["question"] == "mounts"
                  else f"{int(row['prints'])} design(s) printed")
        links = ", ".join(f'<a href="#obj-{escape(store.file_key(str(o)))}">{escape(str(o))}</a>'
                          for o in row["uncovered"])
        page.parts.append(f'<p class="uncovered">Not held with {escape(budget)}: {links}</p>')


def best_pairs(coverage: pd.DataFrame) -> pd.DataFrame:
    """Per object: its load, the best and the second-best holding pair with their margins,
    the pairs holding it, and where none does, the strongest pair's reason."""
    rows = []
    for obj, g in coverage.groupby("object", sort=False):
        held = g[g.covered].sort_values("margin", ascending=False)
        row: dict[str, Any] = {"object": obj, "load (N)": g.load_n.iloc[0],
                               "mass from": g.mass_source.iloc[0], "pairs holding": len(held),
                               "best pair": None, "margin": None, "runner-up": None,
                               "runner-up margin": None, "why not held": ""}
        if len(held):
            row["best pair"], row["margin"] = held.pair.iloc[0], float(held.margin.iloc[0])
        if len(held) > 1:
            row["runner-up"] = held.pair.iloc[1]
            row["runner-up margin"] = float(held.margin.iloc[1])
        if not len(held):
            strongest = g.sort_values("least_break_n", ascending=False, na_position="last")
            row["why not held"] = f"{strongest.pair.iloc[0]}: {strongest.reason.iloc[0]}"
        rows.append(row)
    return pd.DataFrame(rows)
