"""Build a run's HTML report and the index over runs.

``build_report(run_dir)`` reads the run's Parquet tables and manifest and writes
``run_dir/report.html`` with the paper's figures for this run (Fig 4, 5, 6, 7, 10, 11; Fig 13
once the stability stage exists), ``run_dir/report_data/*.csv`` (every chart's numbers) and
``run_dir/figures/*.svg`` (the key charts, ready for a paper). It is a pure function of the run
directory and the catalog files the manifest names: rebuilding gives the same HTML apart from the
build-time line.

Offline by construction: plotly's JavaScript is inlined once in the report's head (about 4.8 MB),
so the file opens anywhere without a network; the grasp pictures (``figures/grasps/*.svg``) and
the objects' interactive views (``report_data/plans/*.js``) sit beside it and are loaded only
when shown or asked for, so the page stays the same few MB whatever the dataset size. No fonts,
images or scripts are fetched from anywhere else. Every string from a catalog, a mesh file or a
table is escaped.

At dataset size the page must not hold a WebGL context per object (Chromium keeps 16 per page):
every planned grasp is a static picture drawn offline (:mod:`reports.grasps`), plotly figures
are drawn when they come near the screen and released when they leave it, and an object's 3-D
view opens in one shared viewer.
"""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from html import escape
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import pandas as pd
import plotly.graph_objects as go
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from reports import grasps, recommendation, render, summary, svg
from tipforge import bezier, store
from tipforge.atomic import write_text
from tipforge.catalog import load_catalog
from tipforge.clustering import adjusted_rand_index
from tipforge.defaults import DYNAMOMETER_LIMIT
from tipforge.errors import TipforgeError
from tipforge.gripper import GripperSpec
from tipforge.runs import read_manifest
from tipforge.runview import benchmark_counts, evaluated_benchmark, read_evaluated
from tipforge.shapes import build_mesh

#: Display budget: contact areas thinned to at most this many points each, so the report
#: stays small and opens fast (meshes: :mod:`reports.grasps`).
MAX_AREA_POINTS = 400
BUILD_MARK = "<!-- build-time -->"


def _table_or_none(run_dir: Path, name: str) -> pd.DataFrame | None:
    """A table of the run, None where the run has none; a table that is there but unreadable or
    of another schema is an error naming its file (:func:`tipforge.store.read_table`)."""
    if not (Path(run_dir) / f"{name}.parquet").is_file():
        return None
    return read_evaluated(run_dir, name).to_pandas()


def _json_for_script(obj: Any) -> str:
    text = json.dumps(obj, allow_nan=False, default=_jsonable)
    # inside <script> nothing may close the element or open a comment
    return text.replace("&", "\\u0026").replace("<", "\\u003c").replace(">", "\\u003e")


def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


class _Page:
    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self.parts: list[str] = []
        self.figures = 0
        self.pictured: set[str] = set()  # the plans that got a picture (the dataset links them)
        self.csv_dir = run_dir / "report_data"
        self.svg_dir = run_dir / "figures"

    def h2(self, text: str, anchor: str) -> None:
        self.parts.append(f'<h2 id="{escape(anchor)}">{escape(text)}</h2>')

    def p(self, text: str, cls: str = "") -> None:
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{escape(text)}</p>")

    def missing(self, text: str) -> None:
        self.parts.append(f'<p class="missing">{escape(text)}</p>')

    def table(self, df: pd.DataFrame, caption: str = "") -> None:
        self.parts.append(_html_table(df, caption))

    def figure(self, fig: go.Figure, name: str, data: pd.DataFrame | None = None,
               caption: str = "") -> None:
        self.figures += 1
        fid = f"fig-{self.figures}"
        spec = _without_template(json.loads(fig.to_json()))
        self.parts.append(f'<figure><div class="plot" id="{fid}"></div>'
                          f'<script type="application/json" data-figure="{fid}">'
                          f"{_json_for_script(spec)}</script>")
        if caption:
            self.parts.append(f"<figcaption>{escape(caption)}</figcaption>")
        if data is not None:
            self.csv_dir.mkdir(exist_ok=True)
            write_text(self.csv_dir / f"{name}.csv", data.to_csv(index=False))
            href = escape(quote(f"report_data/{name}.csv"))
            self.parts.append(f'<details><summary>numbers (<a href="{href}">{escape(name)}.csv'
                              f"</a>)</summary>{_html_table(data)}</details>")
        self.parts.append("</figure>")

    def write_svg(self, name: str, text: str) -> None:
        self.svg_dir.mkdir(exist_ok=True)
        write_text(self.svg_dir / f"{name}.svg", text)

    def write_grasp(self, name: str, text: str) -> None:
        """A grasp picture, ``figures/grasps/<name>.svg`` (loaded lazily by the page)."""
        (self.svg_dir / "grasps").mkdir(parents=True, exist_ok=True)
        write_text(self.svg_dir / "grasps" / f"{name}.svg", text)
        self.pictured.add(name)

    def write_viewer(self, key: str, spec: dict[str, Any]) -> str:
        """An object's interactive figure as a script the page loads on demand; returns its
        path relative to the report."""
        folder = self.csv_dir / "plans"
        folder.mkdir(parents=True, exist_ok=True)
        write_text(folder / f"{key}.js", f"tipforgeViewer.show({json.dumps(key)}, "
                   f"{_json_for_script(_without_template(spec))});\n")
        return f"report_data/plans/{key}.js"

    def data(self, name: str, df: pd.DataFrame, folded: bool = True) -> None:
        """A table's numbers as CSV beside the report, linked (and, with ``folded``, shown
        folded in the page)."""
        self.csv_dir.mkdir(exist_ok=True)
        write_text(self.csv_dir / f"{name}.csv", df.to_csv(index=False))
        href = escape(quote(f"report_data/{name}.csv"))
        link = f'numbers (<a href="{href}">{escape(name)}.csv</a>)'
        self.parts.append(f"<details><summary>{link}</summary>{_html_table(df)}</details>"
                          if folded else f"<p>{link}</p>")


def _without_template(spec: dict[str, Any]) -> dict[str, Any]:
    """A figure spec without plotly's default template (7 kB per figure): the page holds it
    once (:data:`RENDER` puts it back before drawing)."""
    spec.get("layout", {}).pop("template", None)
    return spec


def _template() -> str:
    return _json_for_script(json.loads(go.Figure().to_json())["layout"].get("template", {}))


def _fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _html_table(df: pd.DataFrame, caption: str = "") -> str:
    head = "".join(f"<th>{escape(str(c))}</th>" for c in df.columns)
    rows = "".join("<tr>" + "".join(f"<td>{escape(_fmt(v))}</td>" for v in row) + "</tr>"
                   for row in df.itertuples(index=False))
    cap = f"<caption>{escape(caption)}</caption>" if caption else ""
    return f'<table class="data">{cap}<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>'


def _thin(points: np.ndarray, limit: int) -> np.ndarray:
    step = max(1, math.ceil(len(points) / limit))
    return points[::step]


# --- sections ----------------------------------------------------------------------------------

def _summary(page: _Page, manifest: dict[str, Any], plans: pd.DataFrame | None,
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
    boxes = [_html_table(pd.DataFrame(rows), "what each stage read, in order"),
             _html_table(pd.DataFrame([{"stage": k, "seconds": v} for k, v in timings.items()]),
                         "timings"),
             _html_table(pd.DataFrame([{"package": k, "version": v} for k, v in versions.items()]
                                      + [{"package": "git revision",
                                          "version": manifest.get("git_revision")}]),
                         "versions")]
    for group, values in params.items():
        flat_params = pd.json_normalize(values, sep=".").T.reset_index()
        flat_params.columns = ["parameter", "value"]
        boxes.append(_html_table(flat_params, f"{group} parameters and seeds"))
    page.parts.append('<div class="cols">' + "".join(f"<div>{b}</div>" for b in boxes)
                      + "</div>")
    page.parts.append('<h3 id="failures">Failures</h3>')
    fails: list[dict[str, Any]] = []
    if plans is not None:
        for r in plans[plans.status == "failed"].itertuples():
            fails.append({"object": r.object, "stage": f"evaluate ({r.pair})",
                          "message": r.message})
    if fingertips is not None:
        for r in fingertips[~fingertips.converged].itertuples():
            fails.append({"object": f"fingertip {r.fingertip}", "stage": "design",
                          "message": r.status})
    if fails:
        page.parts.append('<div id="failure-list">' + _html_table(pd.DataFrame(fails))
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


def _benchmarks(page: _Page, manifest: dict[str, Any]) -> None:
    """Which of the run's evaluations the page shows, where it holds several."""
    counts = benchmark_counts(page.run_dir)
    if len(counts) < 2:
        return
    shown = evaluated_benchmark(manifest)
    others = ", ".join(f"{name or 'an earlier one'} ({n} plans)"
                       for name, n in counts.items() if name != shown)
    page.p(f"This run was evaluated on several benchmark catalogs; the page shows the last, "
           f"{shown} ({counts.get(shown or '', 0)} plans). Its tables keep the others' rows "
           f"too (column benchmark): {others}; `tipforge evaluate RUN --benchmark F` on one of "
           f"them shows it here again (its plans come from the cache).", "benchmarks")


def _primitives(page: _Page, areas: pd.DataFrame | None, elbow: pd.DataFrame | None,
                prim: pd.DataFrame | None) -> None:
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
    points = store.points_from_column(store.read_table(page.run_dir, "contact_areas")
                                      .column("points"))
    fig = go.Figure()
    cols = math.ceil(math.sqrt(len(points)))
    primitive_of = dict(zip(merged.area_id, merged.primitive, strict=True))
    for k, (row, pts) in enumerate(zip(merged.itertuples(), points, strict=True)):
        colour = svg.PALETTE[int(primitive_of[row.area_id]) % len(svg.PALETTE)]
        q = _thin(pts, MAX_AREA_POINTS) * 1e3
        off = np.array([(k % cols) * 30.0, -(k // cols) * 30.0, 0.0])
        fig.add_trace(go.Scatter3d(
            x=q[:, 0] + off[0], y=q[:, 1] + off[1], z=q[:, 2], mode="markers",
            marker={"size": 2, "color": colour},
            name=f"area {row.area_id}: {row.object} ({row.label}) → primitive {row.primitive}"))
    fig.update_layout(title="Training contact areas in their contact frames, coloured by "
                      "primitive (mm)", height=560, scene={"aspectmode": "data"})
    page.figure(fig, "areas", merged)


def _fingertips(page: _Page, tips: pd.DataFrame | None, res: pd.DataFrame | None,
                areas: pd.DataFrame | None, prim: pd.DataFrame | None) -> None:
    page.h2("Fingertips (Fig 4, Fig 7)", "fingertips")
    if tips is None or res is None or areas is None or prim is None:
        page.missing("No fingertip designs in this run: the fingertips table is missing.")
        return
    page.table(tips[["fingertip", "primitive", "n_areas", "objective", "initial_objective",
                     "converged", "status", "iterations", "seconds"]], "designs")
    points = store.points_from_column(store.read_table(page.run_dir, "contact_areas")
                                      .column("points"))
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
            q = _thin(by_id[aid], MAX_AREA_POINTS) * 1e3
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


def _planning(page: _Page, plans: pd.DataFrame | None, points: pd.DataFrame | None,
              manifest: dict[str, Any]) -> None:
    page.h2("Planning on novel objects (Fig 5, Fig 10, Fig 11)", "planning")
    if plans is None or points is None:
        page.missing("No grasp planning in this run: the plans table is missing.")
        return
    ok = plans[plans.status == "ok"]
    objects = list(dict.fromkeys(plans.object))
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
    catalog = _benchmark_catalog(page, manifest)
    designs = (store.load_designs(page.run_dir / "fingertips.parquet")
               if (page.run_dir / "fingertips.parquet").is_file() else {})
    gripper = _recorded_gripper(manifest)
    page.parts.append(VIEWER)
    page.p("Each picture (Fig 10): the object (grey) and, drawn over it, the fingertip on c1 "
           "(blue: the pair's first fingertip, tip_a) and on c2 (red), the gripper's rigid "
           "bodies closed onto them (translucent), the two contacts (black) and the contacts of "
           "the feasible lines searched per level (Fig 5: yellow, orange, red). The camera looks "
           "across the object's first grasp, palm at the top. \"Open in 3-D\" loads the "
           "object's interactive view into one viewer.")
    for obj in objects:
        key = store.file_key(obj)
        page.parts.append(f'<h3 id="obj-{escape(key)}">{escape(obj)}</h3>')
        rows = ok[ok.object == obj]
        others = plans[(plans.object == obj) & (plans.status != "ok")]
        if len(others):
            page.p("No grasp: " + ", ".join(f"{p} ({s})" for p, s in
                                            zip(others.pair, others.status, strict=True)) + ".")
        if rows.empty:
            continue
        mesh = None
        if catalog is not None and obj in catalog.names:
            try:
                mesh = build_mesh(catalog[obj])
            except TipforgeError as exc:
                page.missing(f"Mesh of {obj} cannot be built: {exc}")
        missing = [t for r in rows.itertuples() for t in (r.tip_a, r.tip_b) if t not in designs]
        if mesh is None or missing:
            page.missing(f"No pictures of {obj}: " + (f"fingertips {sorted(set(missing))} are "
                         "not in the run's designs" if missing else "its mesh is not available"))
            continue
        searched = points[points.object == obj]
        pictures = grasps.object_pictures(mesh, obj, rows, designs, gripper, searched)
        page.write_grasp(key, pictures.object_svg)
        back = escape(quote(f"figures/grasps/{key}.svg"))
        tiles = []
        for r in rows.itertuples():
            name = f"{key}__{store.file_key(r.pair)}"
            page.write_grasp(name, pictures.pair_svgs[r.pair])
            src = escape(quote(f"figures/grasps/{name}.svg"))
            size = f'width="{render.SIZE[0]}" height="{render.SIZE[1]}"'
            tiles.append(f'<figure class="grasp" id="plan-{escape(name)}"><div class="stack">'
                         f'<img src="{back}" loading="lazy" {size} alt="{escape(obj)}">'
                         f'<img src="{src}" loading="lazy" {size} '
                         f'alt="{escape(obj)} × {escape(r.pair)}"></div><figcaption>'
                         f"{escape(r.pair)}: {r.rms_mm:.3f} mm RMS, opening "
                         f"{_fmt(None if pd.isna(r.opening) else r.opening * 1e3)} mm"
                         "</figcaption></figure>")
        page.parts.append('<div class="grasps">' + "".join(tiles) + "</div>")
        spec = grasps.viewer_figure(mesh, obj, rows, designs, searched)
        script = page.write_viewer(key, spec)
        page.parts.append(f'<button class="view3d" data-src="{escape(quote(script))}" '
                          f'data-key="{escape(key)}">Open {escape(obj)} in 3-D</button>')
        cols = ["pair", "tip_a", "tip_b", "swapped", "cost", "rms_mm", "c1", "c2", "seconds"]
        page.data(f"plan_{key}", rows[cols])


def _benchmark_catalog(page: _Page, manifest: dict[str, Any]) -> Any:
    """The benchmark catalog the last evaluation read (its meshes draw the pictures)."""
    cat_path = manifest.get("catalogs", {}).get("benchmark", {}).get("path")
    if cat_path and Path(cat_path).is_file():
        try:
            return load_catalog(cat_path)
        except TipforgeError as exc:
            page.missing(f"Benchmark catalog {cat_path} cannot be read: {exc}")
            return None
    page.missing(f"Benchmark catalog {cat_path!r} is not available: the pictures of the "
                 "planned grasps need its meshes.")
    return None


def _recorded_gripper(manifest: dict[str, Any]) -> GripperSpec | None:
    """The gripper the last evaluation planned with, as its manifest recorded it."""
    record = (manifest.get("parameters", {}).get("evaluate", {}).get("planner", {})
              .get("gripper"))
    return GripperSpec.from_dict(record) if isinstance(record, dict) else None


def _dataset(page: _Page, run_dir: Path, plans: pd.DataFrame | None) -> None:
    """One sortable table of every (object, pair), and the per-pair statistics the command
    line prints (medians and means)."""
    page.h2("Dataset: every object and pair", "dataset")
    if plans is None:
        page.missing("No grasp planning in this run: the plans table is missing.")
        return
    stats = pd.DataFrame(summary.evaluation_summary(run_dir)["pairs"])
    page.table(stats, "Per pair over the feasible plans (the same figures as the command line)")
    table = plans[["object", "pair", "status", "feasible", "rms_mm", "opening", "clearance",
                   "seconds"]].copy()
    table["opening"] = table.opening * 1e3
    table["clearance"] = table.clearance * 1e3
    stab = _table_or_none(run_dir, "stability")
    if stab is not None and not stab.empty:
        force = summary.paper_break_force(stab).stack().rename("break force (N)")
        table = table.merge(force.reset_index(), on=["object", "pair"], how="left")
    rob = _table_or_none(run_dir, "robustness")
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
        "<tr>" + "".join(f'<td data-v="{escape(_sort_value(v))}">{escape(_fmt(v))}</td>'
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


def _stability(page: _Page, run_dir: Path) -> None:
    page.h2("Stability and robustness (Fig 13)", "stability")
    stab = _table_or_none(run_dir, "stability")
    rob = _table_or_none(run_dir, "robustness")
    if stab is None or rob is None:
        page.missing("Not computed in this run: the stability and robustness tables are "
                     "missing, so there are no break forces to draw against the "
                     "dynamometer's 30 N limit.")
        return
    if stab.empty:
        page.missing("No feasible grasp in this run, so nothing was pull-tested.")
        return
    force = summary.paper_break_force(stab)
    objects, pairs = list(force.index), list(force.columns)
    fig = go.Figure([go.Bar(x=objects, y=force[p], name=p) for p in pairs])
    fig.add_hline(y=DYNAMOMETER_LIMIT, line_dash="dash", line_color="black",
                  annotation_text="dynamometer limit 30 N")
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
                      "dynamometer records it (minimum over ±X^F, ±Z^F, capped at 30 N)",
                      yaxis_title="N", yaxis_range=[0, DYNAMOMETER_LIMIT * 1.05], height=400)
    page.figure(fig, "break_force_paper", capped.reset_index(),
                "A grasp the dynamometer cannot break reads 30 N; the paper explains forces "
                "above it by caging.")
    page.write_svg("break_force_paper", svg.grouped_bars(
        objects, {p: [None if pd.isna(v) else float(v) for v in capped[p]] for p in pairs},
        "Fig 13: break force (min over ±X, ±Z, capped at 30 N)", "N"))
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
    lines = summary.stability_summary(run_dir)
    page.parts.append("<ul>" + "".join(f"<li>{escape(x)}</li>" for x in lines) + "</ul>")


def _physics(page: _Page, run_dir: Path) -> None:
    check = _table_or_none(run_dir, "physics_check")
    if check is None:
        return  # an optional stage (tipforge physics): no section when it has not run
    page.h2("Physics check: the pull test in MuJoCo", "physics")
    if check.empty:
        page.missing("The physics check simulated no plan.")
        return
    figures = summary.physics_agreement(run_dir)
    page.table(pd.DataFrame([{"direction": d, **v} for d, v in figures["directions"].items()]),
               "Break force, model against MuJoCo, per direction: Spearman rank correlation "
               "over plans (undefined where one side's forces do not vary) and median ratio "
               "MuJoCo / model")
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


STYLE = """
body{font-family:sans-serif;margin:1.5em auto;max-width:1200px;color:#222;padding:0 1em}
h1{font-size:1.6em} h2{border-bottom:1px solid #ccc;margin-top:2em}
table.data{border-collapse:collapse;font-size:.85em;margin:.6em 0}
table.data td,table.data th{border:1px solid #ddd;padding:2px 6px;text-align:left}
table.data caption{text-align:left;font-weight:bold;padding:.3em 0}
.missing{color:#8a6d3b;background:#fcf8e3;padding:.5em;border:1px solid #faebcc}
.cols{display:flex;flex-wrap:wrap;gap:0 2em;align-items:flex-start}
figure{margin:1em 0} .plot{width:100%;min-height:300px} nav a{margin-right:1em}
.grasps{display:flex;flex-wrap:wrap;gap:.5em} figure.grasp{margin:0;border:1px solid #ddd}
figure.grasp figcaption{font-size:.8em;padding:2px 4px}
.stack{position:relative;width:360px;height:280px} .stack img{position:absolute;left:0;top:0}
table.sortable th{cursor:pointer} table.sortable th.asc:after{content:" ▲"}
table.sortable th.desc:after{content:" ▼"}
dialog#viewer{width:90vw;max-width:1100px;padding:.5em} #viewer-plot{width:100%;height:620px}
"""

VIEWER = """<dialog id="viewer"><form method="dialog"><button>close</button></form>
<div id="viewer-plot"></div></dialog>"""

RENDER = """
// Figures are drawn when they come near the screen and released (Plotly.purge frees their
// WebGL context) when they go far from it, so a page of any length holds only the few live
// contexts on screen; the 3-D view of an object opens in one shared viewer.
var config = {responsive: true, displaylogo: false};
function withTemplate(spec) { spec.layout.template = TIPFORGE_TEMPLATE; return spec; }
var observer = new IntersectionObserver(function (entries) {
  entries.forEach(function (e) {
    var div = e.target;
    if (e.isIntersecting && !div.dataset.drawn) {
      var spec = withTemplate(JSON.parse(document.querySelector(
        'script[data-figure="' + div.id + '"]').textContent));
      Plotly.newPlot(div, spec.data, spec.layout, config);
      div.dataset.drawn = "1";
    } else if (!e.isIntersecting && div.dataset.drawn) {
      Plotly.purge(div);
      delete div.dataset.drawn;
    }
  });
}, {rootMargin: "600px 0px"});
document.querySelectorAll('div.plot').forEach(function (d) { observer.observe(d); });

var tipforgeViewer = {
  loaded: {},
  show: function (key, spec) {
    this.loaded[key] = withTemplate(spec);
    var plot = document.getElementById('viewer-plot');
    Plotly.purge(plot);
    Plotly.newPlot(plot, spec.data, spec.layout, config);
    var dialog = document.getElementById('viewer');
    if (!dialog.open) { dialog.showModal(); }
  },
  open: function (key, src) {
    if (this.loaded[key]) { this.show(key, this.loaded[key]); return; }
    var s = document.createElement('script');
    s.src = src;
    document.body.appendChild(s);
  }
};
var viewerDialog = document.getElementById('viewer');
if (viewerDialog) {
  viewerDialog.addEventListener('close', function () {
    Plotly.purge(document.getElementById('viewer-plot'));
  });
}
document.querySelectorAll('button.view3d').forEach(function (b) {
  b.addEventListener('click', function () {
    tipforgeViewer.open(b.dataset.key, b.dataset.src);
  });
});

document.querySelectorAll('table.sortable').forEach(function (table) {
  table.querySelectorAll('th').forEach(function (th, col) {
    th.addEventListener('click', function () {
      var asc = !th.classList.contains('asc');
      table.querySelectorAll('th').forEach(function (h) { h.classList.remove('asc', 'desc'); });
      th.classList.add(asc ? 'asc' : 'desc');
      var body = table.tBodies[0];
      var rows = Array.prototype.slice.call(body.rows);
      function value(r) {
        var c = r.cells[col];
        return c.dataset.v !== undefined ? c.dataset.v : c.textContent;
      }
      rows.sort(function (a, b) {
        var x = value(a), y = value(b);
        if (x === '' || y === '') { return (x === '') - (y === ''); }  // blanks last
        var nx = Number(x), ny = Number(y);
        var d = (!isNaN(nx) && !isNaN(ny)) ? nx - ny : x.localeCompare(y);
        return asc ? d : -d;
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
"""


def build_report(run_dir: str | Path) -> Path:
    """Write ``run_dir/report.html`` (plus its CSV and SVG files); returns its path."""
    run = Path(run_dir)
    manifest = read_manifest(run)
    areas = _table_or_none(run, "contact_areas")
    elbow = _table_or_none(run, "elbow")
    prim = _table_or_none(run, "primitives")
    tips = _table_or_none(run, "fingertips")
    res = _table_or_none(run, "design_residuals")
    plans = _table_or_none(run, "plans")
    points = _table_or_none(run, "plan_points")
    page = _Page(run)
    _summary(page, manifest, plans, tips)
    _primitives(page, areas, elbow, prim)
    _fingertips(page, tips, res, areas, prim)
    _planning(page, plans, points, manifest)
    _dataset(page, run, plans)
    _stability(page, run)
    _physics(page, run)
    recommendation.section(page, _table_or_none(run, "coverage"),
                           _table_or_none(run, "recommendation"))
    title = f"tipforge run {run.name}"
    built = datetime.now(UTC).isoformat(timespec="seconds")
    html = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{escape(title)}</title><style>{STYLE}</style>"
            f"<script>{get_plotlyjs()}</script></head><body>"
            f"<h1>{escape(title)}</h1>"
            f"<p>{BUILD_MARK}built {escape(built)}{BUILD_MARK} from the tables in this folder; "
            f"created {escape(str(manifest.get('created', '')))}.</p>"
            '<nav><a href="#summary">summary</a><a href="#failures">failures</a>'
            '<a href="#primitives">primitives</a><a href="#fingertips">fingertips</a>'
            '<a href="#planning">planning</a><a href="#dataset">dataset</a>'
            '<a href="#stability">stability</a>'
            + ('<a href="#recommendation">recommendation</a>'
               if all((run / f"{t}.parquet").is_file() for t in ("coverage", "recommendation"))
               else "")
            + '<a href="../index.html">all runs</a></nav>'
            + "\n".join(page.parts) + f"<script>var TIPFORGE_TEMPLATE = {_template()};"
            f"{RENDER}</script></body></html>\n")
    return write_text(run / "report.html", html)


def _headline(run: Path) -> dict[str, Any] | None:
    try:
        manifest = read_manifest(run)
    except TipforgeError:
        return None
    try:
        return _headline_figures(run, manifest)
    except TipforgeError as exc:  # one damaged run must not take the index down
        return {"run": run.name, "created": manifest.get("created", ""),
                "status": manifest.get("status", "completed"), "problem": str(exc)[:200]}


def _headline_figures(run: Path, manifest: dict[str, Any]) -> dict[str, Any]:
    # runs from before statuses were recorded finished; a killed run stays "running"
    row: dict[str, Any] = {"run": run.name, "created": manifest.get("created", ""),
                           "status": manifest.get("status", "completed")}
    elbow = _table_or_none(run, "elbow")
    if elbow is not None:
        row["K"] = int(elbow[elbow.chosen].k.iloc[0])
    res = _table_or_none(run, "design_residuals")
    if res is not None:
        row["design residual (mm)"] = float(res[res.surface == "designed"].rms_mm.mean())
    plans = _table_or_none(run, "plans")
    if plans is not None:
        ok = plans[plans.status == "ok"]
        for pair, v in ok.groupby("pair").rms_mm.mean().items():
            row[f"planner {pair} (mm)"] = float(v)
        flat_cost = ok[ok.pair == "flat-flat"].set_index("object").rms_mm
        designed = ok[ok.pair != "flat-flat"].groupby("object").rms_mm.min()
        common = designed.index.intersection(flat_cost.index)
        row["designed beats flat (residual)"] = (
            f"{int((designed[common] < flat_cost[common]).sum())}/{len(common)}")
    stab = _table_or_none(run, "stability")
    if stab is not None and not stab.empty:
        force = summary.paper_break_force(stab)
        if "flat-flat" in force.columns and len(force.columns) > 1:
            best = force.drop(columns="flat-flat").max(axis=1)
            both = force["flat-flat"].notna() & best.notna()
            row["designed beats flat (break force)"] = (
                f"{int((best[both] > force['flat-flat'][both]).sum())}/{int(both.sum())}")
    return row


#: Runs the index can compare (the newest ones): their per-plan figures are in the page.
INDEX_COMPARABLE_RUNS = 20


def _plan_figures(run: Path) -> list[list[Any]] | None:
    """Per (object, pair) of a run: feasible, residual (mm), break force (N, the paper's
    minimum) and robustness, as compact rows for the index's comparison."""
    plans = _table_or_none(run, "plans")
    if plans is None:
        return None
    table = plans[["object", "pair", "feasible", "rms_mm"]].copy()
    stab = _table_or_none(run, "stability")
    if stab is not None and not stab.empty:
        force = summary.paper_break_force(stab).stack().rename("force").reset_index()
        table = table.merge(force, on=["object", "pair"], how="left")
    else:
        table["force"] = np.nan
    rob = _table_or_none(run, "robustness")
    if rob is not None and not rob.empty:
        table = table.merge(rob[["object", "pair", "success"]], on=["object", "pair"],
                            how="left")
    else:
        table["success"] = np.nan

    def num(v: Any) -> float | None:
        return None if v is None or pd.isna(v) else round(float(v), 4)

    return [[o, p, bool(f), num(r), num(b), num(u)] for o, p, f, r, b, u in zip(
        table.object, table.pair, table.feasible, table.rms_mm, table.force, table.success,
        strict=True)]


INDEX_SCRIPT = """
var runs = JSON.parse(document.getElementById('run-figures').textContent);
var names = Object.keys(runs);
function fill(sel, k) {
  names.forEach(function (n) { var o = document.createElement('option'); o.textContent = n;
    sel.appendChild(o); });
  sel.selectedIndex = Math.min(k, names.length - 1);
}
function cell(v) { return v === null || v === undefined ? '\u2014' : String(v); }
function compare() {
  var a = document.getElementById('run-a').value, b = document.getElementById('run-b').value;
  var old = {}; runs[b].forEach(function (r) { old[r[0] + '\u0000' + r[1]] = r; });
  var body = document.querySelector('#comparison tbody');
  body.textContent = '';
  var shared = 0;
  runs[a].forEach(function (r) {
    var o = old[r[0] + '\u0000' + r[1]];
    if (!o) { return; }
    shared++;
    var d = (r[3] !== null && o[3] !== null) ? Math.round((r[3] - o[3]) * 1e4) / 1e4 : null;
    var f = (r[4] !== null && o[4] !== null) ? Math.round((r[4] - o[4]) * 100) / 100 : null;
    var tr = document.createElement('tr');
    [r[0], r[1], o[2] + ' \u2192 ' + r[2], o[3], r[3], d, o[4], r[4], f, o[5], r[5]].forEach(
      function (v) { var td = document.createElement('td'); td.textContent = cell(v);
        tr.appendChild(td); });
    body.appendChild(tr);
  });
  document.getElementById('shared').textContent = shared + ' (object, pair) plans in both runs';
}
if (names.length >= 2) {
  fill(document.getElementById('run-a'), 0); fill(document.getElementById('run-b'), 1);
  document.getElementById('run-a').addEventListener('change', compare);
  document.getElementById('run-b').addEventListener('change', compare);
  compare();
}
"""


def build_index(runs_root: str | Path) -> Path:
    """Write ``runs_root/index.html``: every run's headline figures, newest first, and a
    comparison of any two of the newest ``INDEX_COMPARABLE_RUNS`` runs on the (object, pair)
    plans they share: feasibility, residual, break force and robustness, old → new."""
    root = Path(runs_root)
    runs = [r for r in (root.iterdir() if root.is_dir() else []) if (r / "manifest.json").is_file()]
    heads = [h for h in (_headline(r) for r in runs) if h is not None]
    heads.sort(key=lambda h: (h["created"], h["run"]), reverse=True)
    parts = ["<h1>tipforge runs</h1>"]
    if not heads:
        parts.append('<p class="missing">No runs yet.</p>')
    else:
        df = pd.DataFrame(heads)
        links = [f'<a href="{escape(r)}/report.html">{escape(r)}</a>' for r in df.run]
        table = _html_table(df)
        for r, link in zip(df.run, links, strict=True):
            table = table.replace(f"<td>{escape(r)}</td>", f"<td>{link}</td>", 1)
        parts.append(table)
    figures = {}
    for h in heads[:INDEX_COMPARABLE_RUNS]:
        try:
            rows = _plan_figures(root / h["run"])
        except TipforgeError:
            rows = None
        if rows is not None:
            figures[h["run"]] = rows
    if len(figures) >= 2:
        new, old = list(figures)[:2]
        head = "".join(f"<th>{escape(c)}</th>" for c in (
            "object", "pair", "feasible", "residual old (mm)", "residual new (mm)",
            "change (mm)", "break force old (N)", "break force new (N)", "change (N)",
            "robustness old", "robustness new"))
        parts.append(
            "<h2>Compare two runs</h2><p>new <select id=\"run-a\"></select> against old "
            "<select id=\"run-b\"></select> <span id=\"shared\"></span></p>"
            f"<noscript><p>Without JavaScript: {escape(old)} → {escape(new)}.</p></noscript>"
            f'<table class="data" id="comparison"><thead><tr>{head}</tr></thead>'
            "<tbody></tbody></table>"
            f'<script type="application/json" id="run-figures">{_json_for_script(figures)}'
            f"</script><script>{INDEX_SCRIPT}</script>")
    elif len(heads) >= 2:
        parts.append('<p class="missing">Fewer than two runs have a plans table to compare.</p>')
    html = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"{INDEX_GENERATOR}<title>tipforge runs</title><style>{STYLE}</style></head><body>"
            + "\n".join(parts) + "</body></html>\n")
    target = root / "index.html"
    if not _ours(target):
        raise ForeignIndexError(f"{target}: exists and was not written by tipforge; the runs index "
                            f"is not written over it (move it, or keep runs in a directory "
                            f"of their own)")
    return write_text(target, html)


class ForeignIndexError(TipforgeError):
    """The runs index's place holds a file tipforge did not write: it is left alone."""


#: The mark of a runs index tipforge wrote: one it may write again.
INDEX_GENERATOR = '<meta name="generator" content="tipforge runs index">'


def _ours(index: Path) -> bool:
    """Whether ``index`` is absent or a runs index tipforge wrote (its generator mark in the
    first kilobytes; indexes written before the mark are recognised by their title)."""
    if not index.exists():
        return True
    try:
        with open(index, "rb") as f:
            head = f.read(4096).decode("utf-8", "replace")
    except OSError:
        return False
    return INDEX_GENERATOR in head or "<title>tipforge runs</title>" in head
