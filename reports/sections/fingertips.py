"""The report's fingertips (Fig 7): each design, its residuals against flat, its areas."""

from __future__ import annotations

import pandas as pd
import plotly.graph_objects as go

from reports import svg
from reports.page import (
    MAX_AREA_POINTS,
    Page,
    thin,
)
from tipforge import bezier
from tipforge.app import store
from tipforge.app.runview import RunView


def section(page: Page, view: RunView) -> None:
    tips, res, areas, prim = (view.frame(n) for n in ("fingertips", "design_residuals",
                                                       "contact_areas", "primitives"))
    page.h2("Fingertips (Fig 4, Fig 7)", "fingertips")
    if tips is None or res is None or areas is None or prim is None:
        page.missing("No fingertip designs in this run: the fingertips table is missing.")
        return
    page.table(tips[["fingertip", "primitive", "n_areas", "objective", "initial_objective",
                     "converged", "status", "iterations", "seconds"]], "designs")
    points = store.points_from_column(view.table("contact_areas").column("points"))
    by_id = dict(zip(areas.area_id, points, strict=True))
    for row in (dict(r) for r in tips.to_dict("records")):
        if row["primitive"] is None or pd.isna(row["primitive"]):
            continue
        d = store.design_from_row({str(k): v for k, v in row.items()})
        grid = bezier.discretise(d.control, (32, 32)).reshape(32, 32, 3) * 1e3
        fig = go.Figure(go.Surface(x=grid[:, :, 0], y=grid[:, :, 1], z=grid[:, :, 2],
                                   colorscale="Greys", opacity=0.8, showscale=False,
                                   name=f"fingertip {row['fingertip']}"))
        members = prim[prim.primitive == row["primitive"]].area_id
        for aid in members:
            q = thin(by_id[aid], MAX_AREA_POINTS) * 1e3
            fig.add_trace(go.Scatter3d(x=q[:, 0], y=q[:, 1], z=q[:, 2], mode="markers",
                                       marker={"size": 2}, name=f"area {aid}"))
        fig.update_layout(title=f"Fingertip {row['fingertip']} and its member contact areas "
                          "(mm, contact frame)", height=460, scene={"aspectmode": "data"})
        page.figure(fig, f"fingertip_{row['fingertip']}",
                    None, f"Surface of fingertip {row['fingertip']} (grey) with the "
                    f"{len(members)} areas of primitive {int(row['primitive'])}.")
    surfaces = [s for s in ("designed", "least-squares", "flat") if (res.surface == s).any()]
    wide = res.pivot_table(index="area_id", columns="surface", values="rms_mm")[surfaces]
    wide = wide.reset_index().merge(areas[["area_id", "object", "label"]], on="area_id")
    own = res[res.surface == "designed"][["area_id", "fingertip"]]
    wide = wide.merge(own, on="area_id")
    names = [f"{a} {o}" for a, o in zip(wide.area_id, wide.object, strict=True)]
    legend = {"designed": "designed fingertip (SQP on eq. 10)",
              "least-squares": "bounded least-squares fit", "flat": "flat fingertip"}
    fig = go.Figure([go.Bar(x=names, y=wide[s], name=legend[s]) for s in surfaces])
    fig.update_layout(barmode="group", title="Residual of every training area against its "
                      "fingertip (RMS height error √γ)", yaxis_title="mm", height=380)
    page.figure(fig, "design_residuals", wide[["area_id", "object", "label", "fingertip",
                                               *surfaces]],
                "Per area: its primitive's designed fingertip, the bounded least-squares "
                "Bézier fit to the same areas (what SQP on eq. 10 improves on) and the flat "
                "fingertip.")
    page.write_svg("design_residuals", svg.grouped_bars(
        names, {s: list(wide[s]) for s in surfaces},
        "Fig 7: design residuals", "RMS height error (mm)"))
