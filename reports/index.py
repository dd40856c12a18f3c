"""The runs index (``runs/index.html``): every run's headline figures, newest first, and a
comparison of any two of the newest on the plans they share."""

from __future__ import annotations

from html import escape
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reports import summary
from reports.page import (
    STYLE,
    html_table,
    json_for_script,
)
from tipforge.app.manifest import Manifest
from tipforge.app.runview import RunView
from tipforge.atomic import write_text
from tipforge.errors import TipforgeError


def _headline(run: Path) -> dict[str, Any] | None:
    try:
        view = RunView.load(run, settle=True)
    except TipforgeError as exc:  # a record that is there but unreadable: listed, with why
        return {"run": run.name, "created": "", "status": "unreadable",
                "problem": str(exc)[:200]}
    if view.manifest is None:  # not a run directory
        return None
    try:
        return _headline_figures(view, view.manifest)
    except TipforgeError as exc:  # one damaged run must not take the index down
        return {"run": run.name, "created": view.manifest.created or "",
                "status": view.manifest.status, "problem": str(exc)[:200]}


def _headline_figures(view: RunView, manifest: Manifest) -> dict[str, Any]:
    # a killed run stays "running" until its manifest is read (RunView.load settles it)
    row: dict[str, Any] = {"run": view.run_dir.name, "created": manifest.created or "",
                           "status": manifest.status}
    elbow = view.frame("elbow")
    if elbow is not None:
        row["K"] = int(elbow[elbow.chosen].k.iloc[0])
    res = view.frame("design_residuals")
    if res is not None:
        row["design residual (mm)"] = float(res[res.surface == "designed"].rms_mm.mean())
    plans = view.frame("plans")
    if plans is not None:
        ok = plans[plans.status == "ok"]
        for pair, v in ok.groupby("pair").rms_mm.mean().items():
            row[f"planner {pair} (mm)"] = float(v)
        flat_cost = ok[ok.pair == "flat-flat"].set_index("object").rms_mm
        designed = ok[ok.pair != "flat-flat"].groupby("object").rms_mm.min()
        common = designed.index.intersection(flat_cost.index)
        row["designed beats flat (residual)"] = (
            f"{int((designed[common] < flat_cost[common]).sum())}/{len(common)}")
    stab = view.frame("stability")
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
    view = RunView.load(run)
    plans = view.frame("plans")
    if plans is None:
        return None
    table = plans[["object", "pair", "feasible", "rms_mm"]].copy()
    stab = view.frame("stability")
    if stab is not None and not stab.empty:
        force = summary.paper_break_force(stab).stack().rename("force").reset_index()
        table = table.merge(force, on=["object", "pair"], how="left")
    else:
        table["force"] = np.nan
    rob = view.frame("robustness")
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
        table = html_table(df)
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
            f'<script type="application/json" id="run-figures">{json_for_script(figures)}'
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
