"""The report's perception section: what planning on a partial scan (or a cloud file) costs
against planning on the full mesh, per fingertip pair: how many objects still get a plan, how
many of those plans are free of the gripper on the true mesh, the residual on the truth and its
ratio to the same geometry's full-mesh plan, and the planning time."""

from __future__ import annotations

import re
from typing import Any

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.subplots import make_subplots

from reports import svg
from reports.page import Page
from tipforge.app import store
from tipforge.app.runview import RunView
from tipforge.errors import TipforgeError

MESH, CLOUD = "mesh", "cloud"
_VIEWS = re.compile(r"^(\d+) views?$")


def shown(plans: pd.DataFrame | None) -> bool:
    """Whether the section is drawn: some plan was made on something other than a mesh."""
    return (plans is not None and "perception" in plans.columns
            and bool((plans.perception.fillna(MESH) != MESH).any()))


def order(perception: str) -> tuple[Any, ...]:
    """Sort key: mesh, N views (most first), 1 view, cloud, anything else by name."""
    if perception == MESH:
        return (0,)
    m = _VIEWS.match(perception)
    if m:
        return (1, -int(m.group(1)))
    return (2,) if perception == CLOUD else (3, perception)


def section(page: Page, view: RunView) -> None:
    plans = view.frame("plans")
    if not shown(plans):
        return  # every plan on a mesh (or a run from before perception): nothing to compare
    assert plans is not None
    plans = plans.assign(perception=plans.perception.fillna(MESH))
    page.h2("What perception costs: full mesh against partial scans", "perception")
    page.p("A scan's plan (\"N views\": N simulated depth cameras around the object; \"cloud\": "
           "a point-cloud file) is made on the observed points only: contacts lie only where a "
           "point was seen, and the space no camera saw is counted as occupied. Each such plan "
           "is then judged on the object's true mesh, where the fingers closing along the "
           "grasp axis meet it: \"planned\" is the share of objects with a plan, \"free on the "
           "truth\" the share of those plans whose gripper bodies clear the true mesh (\"no "
           "gripper\" in the paper's mode, which has none; \"no true mesh\" for a cloud file), "
           "the residual is the RMS height error per finger on the true mesh, and its ratio "
           "is to the plan of the same geometry's full-mesh entry with the same pair (a mesh "
           "entry's own plan is its baseline; no ratio where the run has no full-mesh "
           "counterpart). Seconds are the planning time per plan, against the mesh plans' "
           "median.")
    baselines, why = _baselines(view, plans)
    if why:
        page.missing(why)
    per_object = object_ratios(plans, baselines)
    summary = perception_summary(plans, per_object)
    page.table(summary.drop(columns=["planned share", "free share"]),
               "Per fingertip pair and perception: objects, share with a plan, share of the "
               "plans free on the true mesh, median residual on the truth, median ratio to "
               "the full mesh's, median seconds per plan and its ratio to the mesh plans'")
    for pair, rows in summary.groupby("pair", sort=False):
        _figure(page, str(pair), rows)
    page.data("perception_objects", per_object)


def _baselines(view: RunView, plans: pd.DataFrame) -> tuple[dict[str, str], str]:
    """Per object of the plans, the catalog entry whose full-mesh plans are its baseline
    (itself for a full-mesh entry), and why there are none (empty: there are)."""
    objects = list(dict.fromkeys(plans.object))
    try:
        catalog = view.catalog
    except TipforgeError as exc:
        return {}, (f"No ratios to the full mesh: the benchmark catalog cannot be read "
                    f"({exc})")
    return baselines_of(catalog, objects), ""


def _full(obj: Any) -> bool:
    return getattr(obj, "views", None) is None and getattr(obj, "cloud", None) is None


def _geometry(obj: Any) -> tuple[str, Any] | None:
    mesh = getattr(obj, "mesh", None)
    if mesh is not None:
        return ("mesh", (str(mesh.path), float(mesh.scale)))
    shape = getattr(obj, "shape", None)
    return None if shape is None else ("shape", shape)


def baselines_of(catalog: Any, objects: list[str]) -> dict[str, str]:
    """Per object named in ``objects`` and in ``catalog``: the name of the entry with no views
    and no cloud of the same geometry (its mesh's path and scale, or an equal shape dict);
    a full-mesh entry is its own. Objects without such an entry are left out."""
    entries = {o.name: o for o in catalog.objects}
    full = [o for o in catalog.objects if _full(o) and _geometry(o) is not None]
    out: dict[str, str] = {}
    for name in objects:
        obj = entries.get(name)
        if obj is None:
            continue
        if _full(obj):
            out[name] = name
            continue
        if getattr(obj, "cloud", None) is not None:
            continue  # a cloud file's geometry is its points: no mesh entry is the same
        geometry = _geometry(obj)
        same = next((o.name for o in full if _geometry(o) == geometry), None)
        if same is not None:
            out[name] = same
    return out


def object_ratios(plans: pd.DataFrame, baselines: dict[str, str]) -> pd.DataFrame:
    """Per plan: its object, pair and perception, whether it has a grasp, its residual on the
    truth, the baseline object and the ratio of the two residuals (null without either)."""
    records: list[dict[Any, Any]] = plans.to_dict("records")
    truth = {(r["object"], r["pair"]): r["truth_rms_mm"] for r in records
             if r["perception"] == MESH}
    rows = []
    for r in records:
        base = baselines.get(r["object"])
        mine = _num(r["truth_rms_mm"])
        ref = None if base is None else _num(truth.get((base, r["pair"])))
        free = r["truth_collision_free"]
        rows.append({"object": r["object"], "pair": r["pair"], "perception": r["perception"],
                     "planned": bool(r["feasible"]), "truth_rms_mm": mine,
                     "truth_collision_free": None if pd.isna(free) else bool(free),
                     "full mesh": base,
                     "ratio": (mine / ref if mine is not None and ref is not None and ref > 0
                               else None),
                     "seconds": float(r["seconds"])})
    return pd.DataFrame(rows, columns=["object", "pair", "perception", "planned",
                                       "truth_rms_mm", "truth_collision_free", "full mesh",
                                       "ratio", "seconds"])


def _num(v: Any) -> float | None:
    return None if v is None or pd.isna(v) else float(v)


def _median(values: pd.Series) -> float | None:
    v = pd.to_numeric(values, errors="coerce").dropna()
    return float(np.median(v)) if len(v) else None


def perception_summary(plans: pd.DataFrame, per_object: pd.DataFrame) -> pd.DataFrame:
    """A row per (pair, perception), perceptions in :func:`order`: the numbers of the table
    (and, for the figure, the shares as numbers)."""
    rows = []
    for pair in dict.fromkeys(plans.pair):
        mine = per_object[per_object.pair == pair]
        mesh_seconds = _median(mine[mine.perception == MESH].seconds)
        for perception in sorted(dict.fromkeys(mine.perception), key=order):
            g = mine[mine.perception == perception]
            grasps = g[g.planned]
            free = grasps.truth_collision_free.dropna()
            planned_share = len(grasps) / len(g) if len(g) else None
            if grasps.empty:
                free_share, free_cell = None, None
            elif grasps.truth_rms_mm.isna().all() and free.empty:
                free_share, free_cell = None, "no true mesh"
            elif free.empty:
                free_share, free_cell = None, "no gripper"
            else:
                free_share = float(free.astype(bool).sum()) / len(grasps)
                free_cell = f"{free_share:.0%}"
            seconds = _median(g.seconds)
            rows.append({
                "pair": pair, "perception": perception, "objects": int(g.object.nunique()),
                "with a plan": None if planned_share is None else f"{planned_share:.0%}",
                "free on the truth": free_cell,
                "median residual on truth (mm)": _median(grasps.truth_rms_mm),
                "median ratio to full mesh": _median(g.ratio),
                "median seconds": seconds,
                "seconds / mesh": (seconds / mesh_seconds if seconds is not None
                                   and mesh_seconds else None),
                "planned share": planned_share, "free share": free_share})
    return pd.DataFrame(rows)


def _figure(page: Page, pair: str, rows: pd.DataFrame) -> None:
    perceptions = [str(p) for p in rows.perception]
    labels = ["full mesh" if p == MESH else p for p in perceptions]
    fig = make_subplots(rows=1, cols=2, subplot_titles=(
        "median residual on the true mesh", "shares planned and free on the truth"))
    colours = [svg.PALETTE[i % len(svg.PALETTE)] for i in range(len(labels))]
    fig.add_trace(go.Bar(x=labels, y=rows["median residual on truth (mm)"], marker_color=colours,
                         name="residual", showlegend=False), row=1, col=1)
    fig.add_trace(go.Bar(x=labels, y=rows["planned share"], name="planned"), row=1, col=2)
    fig.add_trace(go.Bar(x=labels, y=rows["free share"], name="free on the truth"),
                  row=1, col=2)
    fig.update_yaxes(title_text="mm", row=1, col=1)
    fig.update_yaxes(title_text="share", range=[0, 1.05], tickformat=".0%", row=1, col=2)
    fig.update_layout(barmode="group", height=380,
                      title=f"{pair}: " + " vs ".join(labels))
    data = rows[["pair", "perception", "objects", "planned share", "free share",
                 "median residual on truth (mm)", "median ratio to full mesh",
                 "median seconds", "seconds / mesh"]].reset_index(drop=True)
    page.figure(fig, f"perception_{store.file_key(pair)}", data,
                "Missing bars: no plan, or no judgement on the true mesh (a cloud file) or no "
                "gripper to clear it (the paper's mode).")
