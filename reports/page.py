"""The report's page kit: the page being built (headings, tables, figures drawn lazily, CSV and
SVG beside it), table formatting, and the page's style and scripts."""

from __future__ import annotations

import json
import math
from html import escape
from pathlib import Path
from typing import Any
from urllib.parse import quote

import numpy as np
import pandas as pd
import plotly.graph_objects as go

from tipforge.atomic import write_text

#: Display budget: contact areas thinned to at most this many points each, so the report
#: stays small and opens fast (meshes: :mod:`reports.grasps`).
MAX_AREA_POINTS = 400


BUILD_MARK = "<!-- build-time -->"


def json_for_script(obj: Any) -> str:
    text = json.dumps(obj, allow_nan=False, default=jsonable)
    # inside <script> nothing may close the element or open a comment
    return text.replace("&", "\\u0026").replace("<", "\\u003c").replace(">", "\\u003e")


def jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    raise TypeError(type(x).__name__)


class Page:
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
        self.parts.append(html_table(df, caption))

    def figure(self, fig: go.Figure, name: str, data: pd.DataFrame | None = None,
               caption: str = "") -> None:
        self.figures += 1
        fid = f"fig-{self.figures}"
        spec = without_template(json.loads(fig.to_json()))
        self.parts.append(f'<figure><div class="plot" id="{fid}"></div>'
                          f'<script type="application/json" data-figure="{fid}">'
                          f"{json_for_script(spec)}</script>")
        if caption:
            self.parts.append(f"<figcaption>{escape(caption)}</figcaption>")
        if data is not None:
            self.csv_dir.mkdir(exist_ok=True)
            write_text(self.csv_dir / f"{name}.csv", data.to_csv(index=False))
            href = escape(quote(f"report_data/{name}.csv"))
            self.parts.append(f'<details><summary>numbers (<a href="{href}">{escape(name)}.csv'
                              f"</a>)</summary>{html_table(data)}</details>")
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
                   f"{json_for_script(without_template(spec))});\n")
        return f"report_data/plans/{key}.js"

    def data(self, name: str, df: pd.DataFrame, folded: bool = True) -> None:
        """A table's numbers as CSV beside the report, linked (and, with ``folded``, shown
        folded in the page)."""
        self.csv_dir.mkdir(exist_ok=True)
        write_text(self.csv_dir / f"{name}.csv", df.to_csv(index=False))
        href = escape(quote(f"report_data/{name}.csv"))
        link = f'numbers (<a href="{href}">{escape(name)}.csv</a>)'
        self.parts.append(f"<details><summary>{link}</summary>{html_table(df)}</details>"
                          if folded else f"<p>{link}</p>")


def without_template(spec: dict[str, Any]) -> dict[str, Any]:
    """A figure spec without plotly's default template (7 kB per figure): the page holds it
    once (:data:`RENDER` puts it back before drawing)."""
    spec.get("layout", {}).pop("template", None)
    return spec


def template() -> str:
    return json_for_script(json.loads(go.Figure().to_json())["layout"].get("template", {}))


def fmt(v: Any) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "—"
    if isinstance(v, float | np.floating):
        return f"{float(v):.4g}"
    if isinstance(v, list | tuple | np.ndarray):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def html_table(df: pd.DataFrame, caption: str = "") -> str:
    head = "".join(f"<th>{escape(str(c))}</th>" for c in df.columns)
    rows = "".join("<tr>" + "".join(f"<td>{escape(fmt(v))}</td>" for v in row) + "</tr>"
                   for row in df.itertuples(index=False))
    cap = f"<caption>{escape(caption)}</caption>" if caption else ""
    return f'<table class="data">{cap}<thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>'


def thin(points: np.ndarray, limit: int) -> np.ndarray:
    step = max(1, math.ceil(len(points) / limit))
    return points[::step]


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
