"""Minimal SVG charts (no dependencies) for the figures written beside the report, ready for a
paper: grouped bars and a line with markers. Every string is XML-escaped."""

from __future__ import annotations

from collections.abc import Sequence
from html import escape

PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
           "#7f7f7f", "#bcbd22", "#17becf")


def _frame(width: int, height: int, title: str, ylabel: str) -> list[str]:
    return [f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
            f'viewBox="0 0 {width} {height}" font-family="sans-serif" font-size="11">',
            f'<rect width="{width}" height="{height}" fill="white"/>',
            f'<text x="{width / 2}" y="16" text-anchor="middle" font-size="13">'
            f"{escape(title)}</text>",
            f'<text x="14" y="{height / 2}" transform="rotate(-90 14 {height / 2})" '
            f'text-anchor="middle">{escape(ylabel)}</text>']


def grouped_bars(categories: Sequence[str], series: dict[str, Sequence[float | None]],
                 title: str, ylabel: str, hline: float | None = None) -> str:
    """Bars per category, one colour per series; None values are left out."""
    width, height, left, bottom, top = max(420, 60 + 26 * len(categories) * len(series)), 320, \
        56, 80, 28
    vals = [v for s in series.values() for v in s if v is not None]
    ymax = max([*vals, hline or 0.0, 1e-12]) * 1.1
    plot_w, plot_h = width - left - 10, height - bottom - top
    out = _frame(width, height, title, ylabel)
    out.append(f'<line x1="{left}" y1="{top + plot_h}" x2="{left + plot_w}" y2="{top + plot_h}" '
               f'stroke="black"/>')
    for k in range(5):
        y = top + plot_h - plot_h * k / 4
        out.append(f'<text x="{left - 4}" y="{y + 4}" text-anchor="end">{ymax * k / 4:.3g}</text>')
    group = plot_w / max(1, len(categories))
    bar = group * 0.8 / max(1, len(series))
    for i, cat in enumerate(categories):
        x0 = left + i * group + group * 0.1
        for j, (name, values) in enumerate(series.items()):
            v = values[i]
            if v is None:
                continue
            h = plot_h * v / ymax
            out.append(f'<rect x="{x0 + j * bar:.1f}" y="{top + plot_h - h:.1f}" '
                       f'width="{bar * 0.95:.1f}" height="{h:.1f}" '
                       f'fill="{PALETTE[j % len(PALETTE)]}"><title>{escape(name)} '
                       f"{escape(cat)}: {v:.4g}</title></rect>")
        cx = left + (i + 0.5) * group
        out.append(f'<text x="{cx:.1f}" y="{top + plot_h + 12}" text-anchor="end" '
                   f'transform="rotate(-40 {cx:.1f} {top + plot_h + 12})">{escape(cat)}</text>')
    if hline is not None:
        y = top + plot_h - plot_h * hline / ymax
        out.append(f'<line x1="{left}" y1="{y:.1f}" x2="{left + plot_w}" y2="{y:.1f}" '
                   f'stroke="black" stroke-dasharray="4 2"/>')
    for j, name in enumerate(series):
        out.append(f'<rect x="{left + 8 + 110 * j}" y="{height - 14}" width="10" height="10" '
                   f'fill="{PALETTE[j % len(PALETTE)]}"/><text x="{left + 22 + 110 * j}" '
                   f'y="{height - 5}">{escape(name)}</text>')
    out.append("</svg>")
    return "\n".join(out)


def line(xs: Sequence[float], ys: Sequence[float | None], title: str, xlabel: str,
         ylabel: str, mark: float | None = None) -> str:
    """A line with markers; ``mark`` circles the point at that x."""
    width, height, left, bottom, top = 460, 300, 64, 44, 28
    pts = [(x, y) for x, y in zip(xs, ys, strict=True) if y is not None]
    xmin, xmax = min(xs), max(xs)
    ymax = max([y for _, y in pts] + [1e-300]) * 1.1
    plot_w, plot_h = width - left - 10, height - bottom - top

    def px(x: float) -> float:
        return left + plot_w * (x - xmin) / max(xmax - xmin, 1e-300)

    def py(y: float) -> float:
        return top + plot_h - plot_h * y / ymax

    out = _frame(width, height, title, ylabel)
    out.append(f'<text x="{left + plot_w / 2}" y="{height - 8}" text-anchor="middle">'
               f"{escape(xlabel)}</text>")
    out.append(f'<polyline fill="none" stroke="{PALETTE[0]}" stroke-width="2" points="'
               + " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in pts) + '"/>')
    for x, y in pts:
        r = 6 if mark is not None and x == mark else 3
        fill = PALETTE[3] if r == 6 else PALETTE[0]
        out.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="{r}" fill="{fill}">'
                   f"<title>{x:g}: {y:.4g}</title></circle>")
        out.append(f'<text x="{px(x):.1f}" y="{top + plot_h + 14}" text-anchor="middle">'
                   f"{x:g}</text>")
    out.append("</svg>")
    return "\n".join(out)
