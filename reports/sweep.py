"""The page of a K sweep (``sweep.html``): which number of primitives holds the most of the
benchmark's objects with the fewest designs printed, each K's coverage against the designs
printed (exact, greedy beside it), and a link to every K's run report."""

from __future__ import annotations

import os
from collections.abc import Sequence
from html import escape
from pathlib import Path
from urllib.parse import quote

from reports import svg
from tipforge.app import store, sweep
from tipforge.atomic import write_text


def verdict_line(sweep_dir: Path) -> str:
    """The sweep's verdict in one line, from its ``sweep`` table."""
    rows = store.read_table(sweep_dir, "sweep").to_pylist()
    if not rows:
        return "no K of the sweep was evaluated to the end: see each K's run"
    v = sweep.verdict(rows)
    ks = sorted({r["k"] for r in rows})
    designs = ", ".join(v.designs) or "none: flat only"
    proof = "proven optimal" if v.optimal else "not every K proven optimal"
    return (f"K = {v.k} holds the most objects, {v.covered} of {v.objects}, with the fewest "
            f"designs printed: {v.prints} ({designs}) (K swept: "
            f"{', '.join(map(str, ks))}; {proof})")


def sweep_lines(sweep_dir: Path, run_dirs: dict[int, Path]) -> list[str]:
    """Per K its run and the objects held with 0, 1, ... designs printed, then the verdict
    (none before the sweep's table exists)."""
    if not (Path(sweep_dir) / "sweep.parquet").is_file():
        return []
    rows = store.read_table(sweep_dir, "sweep").to_pylist()
    lines = []
    for k, run in run_dirs.items():
        held = [str(r["covered"]) for r in rows if r["k"] == k]
        objects = next((r["objects"] for r in rows if r["k"] == k), 0)
        lines.append(f"K = {k} ({Path(run).name}): objects held of {objects} with 0, 1, ... "
                     f"designs printed: {', '.join(held) or 'none (its run failed)'}")
    return [*lines, verdict_line(Path(sweep_dir))]


def build_sweep(sweep_dir: str | Path, run_dirs: dict[int, Path]) -> Path:
    """Write ``sweep_dir/sweep.html`` and ``sweep_dir/sweep.svg``; returns the page's path."""
    where = Path(sweep_dir)
    rows = store.read_table(where, "sweep").to_pylist()
    ks = sorted({r["k"] for r in rows})
    most = max((r["prints"] for r in rows), default=0)
    series: dict[str, Sequence[float | None]] = {
        f"K = {k}": [next((float(r["covered"]) for r in rows
                           if r["k"] == k and r["prints"] == n), None)
                     for n in range(most + 1)] for k in ks}
    chart = svg.grouped_bars([str(n) for n in range(most + 1)], series,
                             "Objects held against the designs printed, per K",
                             "objects held (exact)")
    write_text(where / "sweep.svg", chart)
    head = "".join(f"<th>{escape(c)}</th>" for c in (
        "K", "designs printed", "objects held (exact)", "greedy", "of", "designs",
        "proven", "run"))
    body = []
    for r in rows:
        run = run_dirs[r["k"]]
        href = quote(os.path.relpath(Path(run) / "report.html", where))
        body.append("<tr>" + "".join(f"<td>{escape(str(v))}</td>" for v in (
            r["k"], r["prints"], r["covered"], r["greedy_covered"], r["objects"],
            ", ".join(r["designs"]) or "—", "yes" if r["optimal"] else "no"))
            + f'<td><a href="{escape(href)}">{escape(r["run_id"])}</a></td></tr>')
    html = ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>tipforge K sweep {escape(where.name)}</title><style>"
            "body{font-family:sans-serif;margin:1.5em auto;max-width:1100px;padding:0 1em}"
            "table{border-collapse:collapse;font-size:.9em}td,th{border:1px solid #ddd;"
            "padding:2px 6px;text-align:left}</style></head><body>"
            f"<h1>K sweep {escape(where.name)}</h1><p id=\"verdict\">"
            f"{escape(verdict_line(where))}</p>"
            "<p>Every K is designed on the same training areas (computed once) and evaluated "
            "on the same benchmark; its recommendation says how many objects the best N "
            "designs hold (flat free). The verdict is the K that holds the most with every "
            "design printed, then with the fewest prints, then the smallest K.</p>"
            '<img src="sweep.svg" alt="objects held against the designs printed, per K">'
            f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
            "</body></html>\n")
    return write_text(where / "sweep.html", html)
