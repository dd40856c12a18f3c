"""The report's physics check: the pull test in MuJoCo beside the model's."""

from __future__ import annotations

from html import escape
from typing import Any

import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from reports import summary, svg
from reports.page import (
    Page,
)
from tipforge.app import store
from tipforge.app.runview import RunView
from tipforge.physics import CHECK_DIRECTIONS


def section(page: Page, view: RunView) -> None:
    check = view.frame("physics_check")
    if check is None:
        return  # an optional stage (tipforge physics): no section when it has not run
    page.h2("Physics check: the pull test in MuJoCo", "physics")
    if check.empty:
        page.missing("The physics check simulated no plan.")
        return
    figures = summary.physics_agreement(view)
    page.table(pd.DataFrame([{"direction": d, **v} for d, v in figures["directions"].items()]),
               "Break force, model against MuJoCo, per direction: Spearman rank correlation "
               "over plans (undefined where one side's forces do not vary) and median ratio "
               "MuJoCo / model")
    choice = figures["choice"]
    if "grasp" in check:  # the plans' own grasps in the check's directions; the choice below
        check = check[(check.grasp == "chosen") & check.direction.isin(CHECK_DIRECTIONS)]
    directions = list(dict.fromkeys(check.direction))
    fig = make_subplots(rows=1, cols=len(directions), subplot_titles=directions,
                        shared_yaxes=True)
    top = float(max(check.model_force.max(), check.mujoco_force.max(), 1.0))
    for i, d in enumerate(directions, start=1):
        for j, (pair, g) in enumerate(check[check.direction == d].groupby("pair")):
            fig.add_trace(go.Scatter(
                x=g.model_force, y=g.mujoco_force, mode="markers", name=pair,
                legendgroup=pair, showlegend=i == 1,
                marker={"color": svg.PALETTE[j % len(svg.PALETTE)]},
                text=[f"{o} × {pair}, {d}" for o in g.object],
                hovertemplate="%{text}<br>model %{x:.1f} N, MuJoCo %{y:.1f} N<extra></extra>"),
                row=1, col=i)
        fig.add_trace(go.Scatter(x=[0, top], y=[0, top], mode="lines", name="equal",
                                 legendgroup="equal", showlegend=i == 1,
                                 line={"dash": "dot", "color": "black"}), row=1, col=i)
        fig.update_xaxes(title_text="model (N)", row=1, col=i)
    fig.update_yaxes(title_text="MuJoCo (N)", row=1, col=1)
    fig.update_layout(title="Break force per paper direction: the quasi-static model against "
                      "MuJoCo, one dot per plan", height=420)
    page.figure(fig, "physics_check", check, "MuJoCo simulates the printed fingertips (spheres "
                "on their surfaces) on the object (CoACD parts) with the same grip force and "
                "μ, the fingers stiffly coupled; a break is slip onset under a ramped pull.")
    page.p(f"Designed beats flat (minimum over the directions): the two models agree on "
           f"{figures['beats_flat_agree']} (object, pair).")
    if figures["disagree"]:
        items = []
        for v in figures["disagree"]:
            says = "beats" if v["model_beats_flat"] else "does not beat"
            links = " ".join(
                f'<a href="#plan-{escape(name)}">{escape(pair)}</a>'
                for pair in (v["pair"], "flat-flat")
                for name in [f"{store.file_key(v['object'])}__{store.file_key(pair)}"]
                if name in page.pictured)
            items.append(f"<li>{escape(v['object'])} × {escape(v['pair'])}: the model says it "
                         f"{says} flat, MuJoCo the opposite; pictures: {links or 'none'}</li>")
        page.parts.append('<ul id="physics-disagree">' + "".join(items) + "</ul>")
    choice_section(page, choice)


def choice_section(page: Any, choice: dict[str, Any]) -> None:
    """Whether MuJoCo confirms the choice by holding (:func:`tipforge.physics_agreement.
    choice_check`): the count, the verdict (unconfirmed below 80 %) and each exception."""
    if not choice["plans"]:
        return
    verdict = ("confirmed" if choice["confirmed"] else
               "<strong>unconfirmed</strong>: below 80 % of the plans, MuJoCo does not "
               "find that the grasps chosen by holding hold at least as much")
    page.parts.append(
        f'<p id="physics-choice">The choice by holding, checked in MuJoCo: on '
        f'{choice["confirmed_plans"]} of {choice["plans"]} plans whose chosen grasp is not '
        f'the best fit, MuJoCo finds the chosen grasp holds at least as much (least over '
        f'the six directions, within max(1 N, 10 %)): the default\'s choice is '
        f'{verdict}.</p>')
    if choice["exceptions"]:
        page.table(pd.DataFrame(choice["exceptions"]),
                   "Plans where MuJoCo finds the best-fitting grasp holds more than the "
                   "one chosen by holding (N, least over six directions, capped at 30 N)")
