"""The report's contact primitives (Fig 6): the elbow of W(K) and the areas by primitive."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import plotly.graph_objects as go

from reports import svg
from reports.page import (
    MAX_AREA_POINTS,
    Page,
    thin,
)
from tipforge.app import store
from tipforge.app.runview import RunView
from tipforge.clustering import adjusted_rand_index


def section(page: Page, view: RunView) -> None:
    areas, elbow, prim = (view.frame(n) for n in ("contact_areas", "elbow", "primitives"))
    page.h2("Contact primitives (Fig 6)", "primitives")
    if elbow is None or prim is None or areas is None:
        page.missing("No clustering in this run: the elbow and primitives tables are missing.")
        return
    chosen = int(elbow[elbow.chosen].k.iloc[0])
    fig = go.Figure(go.Scatter(x=elbow.k, y=elbow.w * 1e6, mode="lines+markers", name="W(K)"))
    fig.add_trace(go.Scatter(x=[chosen], y=elbow[elbow.chosen].w * 1e6, mode="markers",
                             marker={"size": 16, "symbol": "circle-open", "color": "red"},
                             name=f"chosen K = {chosen}"))
    fig.update_layout(title="Elbow: mean in-class difference W(K)", xaxis_title="K",
                      yaxis_title="W (mm²)", height=360)
    data = elbow[["k", "w", "cost", "lower_bound", "optimal", "status", "expanded", "seconds",
                  "chosen"]]
    page.figure(fig, "elbow", data, "W(K) = Σ Γ(Q_k) / Σ |Q_k|(|Q_k| − 1); the knee by the "
                "Kneedle rule. W is shown in mm² (γ in m² × 10⁶).")
    page.write_svg("elbow", svg.line(list(elbow.k), [None if pd.isna(w) else w * 1e6
                                                     for w in elbow.w],
                                     "Elbow W(K)", "K", "W (mm²)", mark=chosen))
    merged = areas[["area_id", "object", "grasp", "finger", "label", "n_points"]].merge(
        prim[["area_id", "primitive"]], on="area_id")
    ari = adjusted_rand_index(merged.primitive, merged.label)
    page.p(f"K = {chosen}; agreement of the primitives with the catalog's geometry labels "
           f"(adjusted Rand index): {ari:.3f}.")
    page.table(merged, "contact areas per primitive")
    points = store.points_from_column(view.table("contact_areas").column("points"))
    fig = go.Figure()
    cols = math.ceil(math.sqrt(len(points)))
    primitive_of = dict(zip(merged.area_id, merged.primitive, strict=True))
    for k, (row, pts) in enumerate(zip(merged.itertuples(), points, strict=True)):
        colour = svg.PALETTE[int(primitive_of[row.area_id]) % len(svg.PALETTE)]
        q = thin(pts, MAX_AREA_POINTS) * 1e3
        off = np.array([(k % cols) * 30.0, -(k // cols) * 30.0, 0.0])
        fig.add_trace(go.Scatter3d(
            x=q[:, 0] + off[0], y=q[:, 1] + off[1], z=q[:, 2], mode="markers",
            marker={"size": 2, "color": colour},
            name=f"area {row.area_id}: {row.object} ({row.label}) → primitive {row.primitive}"))
    fig.update_layout(title="Training contact areas in their contact frames, coloured by "
                      "primitive (mm)", height=560, scene={"aspectmode": "data"})
    page.figure(fig, "areas", merged)
