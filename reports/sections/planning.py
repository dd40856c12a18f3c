"""The report's planning on novel objects (Fig 5, 10, 11): residuals, and every plan's picture
with its fingertips and gripper."""

from __future__ import annotations

from html import escape
from pathlib import Path
from typing import Any
from urllib.parse import quote

import pandas as pd
import plotly.graph_objects as go

from reports import grasps, render, svg
from reports.page import (
    VIEWER,
    Page,
    fmt,
)
from tipforge.app import store
from tipforge.app.runview import RunView
from tipforge.errors import TipforgeError

#: The plans' columns an object's pictures, 3-D view and table of plans use.
DRAWN = ["object", "pair", "tip_a", "tip_b", "swapped", "cost", "rms_mm", "c1", "c2", "pointing",
         "opening", "seconds"]


def section(page: Page, view: RunView) -> None:
    page.h2("Planning on novel objects (Fig 5, Fig 10, Fig 11)", "planning")
    plans, points = view.frame("plans"), view.frame("plan_points")
    if plans is None or points is None:
        page.missing("No grasp planning in this run: the plans table is missing.")
        return
    # the columns the pictures and the plans' tables read: pandas' row tuples of the whole
    # plans table (60-odd columns) took a fifth of a 100-object report's build
    ok = plans.loc[plans.status == "ok", DRAWN]
    ok_of, points_of = (dict(tuple(f.groupby("object", sort=False))) for f in (ok, points))
    objects = list(dict.fromkeys(plans.object))
    _residuals(page, plans, objects)
    pictured = _pictured(page, view)
    page.parts.append(VIEWER)
    page.p("Each picture (Fig 10): the object (grey) and, drawn over it, the fingertip on c1 "
           "(blue: the pair's first fingertip, tip_a) and on c2 (red), the gripper's rigid "
           "bodies closed onto them (translucent), the two contacts (black) and the contacts of "
           "the feasible lines searched per level (Fig 5: yellow, orange, red). The camera looks "
           "across the object's first grasp, palm at the top. \"Open in 3-D\" loads the "
           "object's interactive view into one viewer.")
    for obj in objects:
        page.parts.append(f'<h3 id="obj-{escape(store.file_key(obj))}">{escape(obj)}</h3>')
        others = plans[(plans.object == obj) & (plans.status != "ok")]
        if len(others):
            page.p("No grasp: " + ", ".join(f"{p} ({s})" for p, s in
                                            zip(others.pair, others.status, strict=True)) + ".")
        rows = ok_of.get(obj)
        if rows is not None:
            _object_pictures(page, view, obj, rows, pictured,
                             points_of.get(obj, points.iloc[:0]))


def _residuals(page: Page, plans: pd.DataFrame, objects: list[str]) -> None:
    """Fig 11: the planner's residual per object and pair (a figure and its SVG)."""
    pairs = list(dict.fromkeys(plans.pair))
    wide = plans.pivot_table(index="object", columns="pair", values="rms_mm").reindex(
        index=objects, columns=pairs)
    fig = go.Figure([go.Bar(x=objects, y=wide[p], name=p) for p in pairs])
    fig.update_layout(barmode="group", title="Planner residual per object and fingertip pair "
                      "(RMS height error per finger, √(cost/2))", yaxis_title="mm",
                      height=400)
    page.figure(fig, "planner_residuals", wide.reset_index(),
                "Missing bars: no feasible grasp (or a failed object), see the summary.")
    page.write_svg("planner_residuals", svg.grouped_bars(
        objects, {p: [None if pd.isna(v) else float(v) for v in wide[p]] for p in pairs},
        "Fig 11: planner residuals", "RMS height error (mm)"))


def _object_pictures(page: Page, view: RunView, obj: str, rows: Any, pictured: bool,
                     searched: pd.DataFrame) -> None:
    """One object's feasible plans: a picture per pair over the object's own, the 3-D view's
    button and the plans' numbers (or why there are no pictures)."""
    key = store.file_key(obj)
    designs, mesh = view.designs, None
    if pictured and obj in view.catalog.names:
        try:
            mesh = view.mesh(obj)
        except TipforgeError as exc:
            page.missing(f"Mesh of {obj} cannot be built: {exc}")
    missing = [t for r in rows.itertuples() for t in (r.tip_a, r.tip_b) if t not in designs]
    if mesh is None or missing:
        page.missing(f"No pictures of {obj}: " + (f"fingertips {sorted(set(missing))} are "
                     "not in the run's designs" if missing else "its mesh is not available"))
        return
    pictures = grasps.object_pictures(mesh, obj, rows, designs, view.gripper, searched)
    page.write_grasp(key, pictures.object_svg)
    back = escape(quote(f"figures/grasps/{key}.svg"))
    size = f'width="{render.SIZE[0]}" height="{render.SIZE[1]}"'
    tiles = []
    for r in rows.itertuples():
        name = f"{key}__{store.file_key(r.pair)}"
        page.write_grasp(name, pictures.pair_svgs[r.pair])
        src = escape(quote(f"figures/grasps/{name}.svg"))
        tiles.append(f'<figure class="grasp" id="plan-{escape(name)}"><div class="stack">'
                     f'<img src="{back}" loading="lazy" {size} alt="{escape(obj)}">'
                     f'<img src="{src}" loading="lazy" {size} '
                     f'alt="{escape(obj)} × {escape(r.pair)}"></div><figcaption>'
                     f"{escape(r.pair)}: {r.rms_mm:.3f} mm RMS, opening "
                     f"{fmt(None if pd.isna(r.opening) else r.opening * 1e3)} mm"
                     "</figcaption></figure>")
    page.parts.append('<div class="grasps">' + "".join(tiles) + "</div>")
    script = page.write_viewer(key, grasps.viewer_figure(mesh, obj, rows, designs, searched))
    page.parts.append(f'<button class="view3d" data-src="{escape(quote(script))}" '
                      f'data-key="{escape(key)}">Open {escape(obj)} in 3-D</button>')
    cols = ["pair", "tip_a", "tip_b", "swapped", "cost", "rms_mm", "c1", "c2", "seconds"]
    page.data(f"plan_{key}", rows[cols])


def _pictured(page: Page, view: RunView) -> bool:
    """Whether the benchmark catalog the last evaluation read is there to draw the pictures
    of the planned grasps with its meshes (else the page says why not)."""
    path = view.catalog_path
    if path and Path(path).is_file():
        try:
            _ = view.catalog  # read now, so a bad catalog is named once
            return True
        except TipforgeError as exc:
            page.missing(f"Benchmark catalog {path} cannot be read: {exc}")
            return False
    page.missing(f"Benchmark catalog {path!r} is not available: the pictures of the "
                 "planned grasps need its meshes.")
    return False
