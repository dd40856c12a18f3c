"""Static 3-D pictures as SVG: an orthographic painter's renderer on numpy arrays.

A report over hundreds of objects cannot hold a live WebGL figure per object (Chromium keeps at
most 16 contexts per page, plotly's docs say 4-8 are safe), so every planned grasp gets a
picture drawn here, offline, without a browser: triangles are projected along a view direction,
shaded by the angle between their normal and a light from the viewer's side, and painted back to
front (the painter's algorithm; a triangle pair that interpenetrates is drawn in the order of
their centroids, which is what a picture at this size needs), in slabs of ``DEPTH_SLAB_PX`` so
that neighbouring faces of one shade share an element. Segments are painted in that order;
points (the planner's searched contacts) after the faces of their group (base or overlay).
Coordinates are whole pixels in relative moves and each face's shade is one of ``SHADES`` CSS
classes, so a picture of a few hundred triangles is 5-20 kB.

Everything here works on plain arrays; nothing imports tipforge.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from html import escape

import numpy as np

#: Picture size in pixels (width, height): a grid of them fits a laptop screen three abreast.
SIZE = (360, 280)
#: Share of the light that does not depend on the normal (so faces seen edge-on stay visible).
AMBIENT = 0.35


@dataclass(frozen=True)
class Layer:
    """Geometry of one colour: faces (n, k, 3) (triangles, or planar-ish quads of a surface
    grid), points (m, 3) and segments (k, 2, 3), all in one frame and unit. ``opacity``
    applies to the layer's faces; ``closed`` faces (a watertight, outward-wound surface) facing
    away from the camera are not drawn; only ``fit`` layers decide the framing (the others may
    run out of the picture); ``overlay`` layers are painted after all others (in their own
    depth order), so what sits on a surface, like a fingertip pressed onto the object, is never
    lost in it."""

    colour: str
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    segments: np.ndarray = field(default_factory=lambda: np.zeros((0, 2, 3)))
    opacity: float = 1.0
    radius: float = 1.6
    label: str = ""
    closed: bool = False
    fit: bool = True
    overlay: bool = False


#: Shades per layer colour: faces are lit in this many steps (one CSS class each), which keeps
#: a picture small and is indistinguishable from continuous shading at this size.
SHADES = 8
#: Depth resolution of the painter's order, in pixels of the picture.
DEPTH_SLAB_PX = 2.0


def view_basis(direction: Sequence[float], up: Sequence[float]) -> np.ndarray:
    """Rows: screen right, screen up, towards the viewer, for a camera looking along
    ``direction`` with ``up`` roughly up. (3, 3) float."""
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d)
    u = np.asarray(up, dtype=np.float64)
    u = u - d * (u @ d)
    if np.linalg.norm(u) < 1e-9:  # up along the view: any perpendicular will do
        u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
    u = u / np.linalg.norm(u)
    right = np.cross(d, u)
    return np.array([right, u, -d])


def _hex(colour: str) -> np.ndarray:
    c = colour.lstrip("#")
    return np.array([int(c[i:i + 2], 16) for i in (0, 2, 4)], dtype=np.float64)


def _css(colour: str, level: int, opacity: float) -> str:
    light = (level + 0.5) / SHADES
    rgb = np.clip(_hex(colour) * (AMBIENT + (1 - AMBIENT) * light), 0, 255).astype(int)
    fill = "#{:02x}{:02x}{:02x}".format(*rgb)
    # a hairline of the fill (path{stroke-width}) closes anti-aliasing seams between faces
    edge = f";stroke:{fill}" if opacity >= 1 else ";stroke:none"
    alpha = "" if opacity >= 1 else f";fill-opacity:{opacity:g}"
    return f"fill:{fill}{edge}{alpha}"


def _path(xy: np.ndarray) -> str:
    """A closed polygon in relative integer moves: ``M x y l dx dy ... z``."""
    q = np.rint(xy).astype(int)
    d = np.diff(q, axis=0)
    return f"M{q[0, 0]} {q[0, 1]}" + "".join(f"l{a} {b}" for a, b in d) + "z"


@dataclass(frozen=True)
class Framing:
    """Where a picture's camera looks: the screen-plane point at the picture's centre and the
    pixels per unit. Pictures with one framing and one basis line up when stacked."""

    mid: np.ndarray
    scale: float


def framing(points: np.ndarray, basis: np.ndarray, size: tuple[int, int] = SIZE,
            margin: float = 0.06) -> Framing:
    """The framing that fits ``points`` (n, 3) into ``size`` with ``margin`` on each side,
    equal scale on both axes."""
    w, h = size
    q = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ basis.T
    lo, hi = q[:, :2].min(axis=0), q[:, :2].max(axis=0)
    span = np.maximum(hi - lo, 1e-12)
    scale = float(min(w * (1 - 2 * margin) / span[0], h * (1 - 2 * margin) / span[1]))
    return Framing(mid=(lo + hi) / 2, scale=scale)


def picture(layers: Sequence[Layer], basis: np.ndarray, frame: Framing | None = None,
            size: tuple[int, int] = SIZE, title: str = "", background: bool = True) -> str:
    """An SVG picture of the layers seen through ``basis`` (:func:`view_basis`), framed by
    ``frame`` (default: :func:`framing` of the ``fit`` layers). Without ``background`` the
    picture is transparent, to be stacked over another of the same framing."""
    w, h = size
    if frame is None:
        fit = [np.concatenate([lay.faces.reshape(-1, 3), lay.points.reshape(-1, 3),
                               lay.segments.reshape(-1, 3)]) for lay in layers if lay.fit]
        allp = np.concatenate(fit) if fit else np.zeros((0, 3))
        if len(allp) == 0:
            return _svg(w, h, title, [], [], background)
        frame = framing(allp, basis, size)
    items: list[tuple[bool, float, str, str]] = []  # (overlay, depth, class, path or element)
    styles: list[str] = []
    for li, lay in enumerate(layers):
        layer_items, layer_styles = _layer(li, lay, basis, frame, size)
        items += layer_items
        styles += layer_styles
    return _svg(w, h, title, styles, _painted(items, frame.scale), background)


def _screen(p: np.ndarray, basis: np.ndarray, frame: Framing, size: tuple[int, int]
            ) -> np.ndarray:
    """Points (..., 3) on the picture (..., 2), pixels."""
    w, h = size
    s = p.reshape(-1, 3) @ basis.T
    xy = np.column_stack([w / 2 + (s[:, 0] - frame.mid[0]) * frame.scale,
                          h / 2 - (s[:, 1] - frame.mid[1]) * frame.scale])
    return xy.reshape(*p.shape[:-1], 2)


def _layer(li: int, lay: Layer, basis: np.ndarray, frame: Framing, size: tuple[int, int]
           ) -> tuple[list[tuple[bool, float, str, str]], list[str]]:
    """Layer ``li``'s drawing items (overlay, depth, class, path) and its CSS classes: faces
    shaded by how squarely they face the camera (back faces of closed layers culled), line
    segments, and dots."""
    items: list[tuple[bool, float, str, str]] = []
    styles: list[str] = []
    top = lay.overlay
    if len(lay.faces):
        t = np.asarray(lay.faces, dtype=np.float64)
        normal = np.cross(t[:, 1] - t[:, 0], t[:, -1] - t[:, 0])
        length = np.linalg.norm(normal, axis=1)
        keep = length > 0
        t, normal = t[keep], normal[keep] / length[keep, None]
        facing = normal @ basis[2]
        if lay.closed:
            t, facing = t[facing > 0], facing[facing > 0]
        level = np.minimum((np.abs(facing) * SHADES).astype(int), SHADES - 1)
        depth = t.mean(axis=1) @ basis[2]
        xy = _screen(t, basis, frame, size)
        for k in range(len(t)):
            items.append((top, float(depth[k]), f"c{li}s{level[k]}", _path(xy[k])))
        styles += [f".c{li}s{v}{{{_css(lay.colour, v, lay.opacity)}}}"
                   for v in sorted(set(level.tolist()))]
    if len(lay.segments):
        s = np.asarray(lay.segments, dtype=np.float64)
        depth = s.mean(axis=1) @ basis[2]
        xy = np.rint(_screen(s, basis, frame, size)).astype(int)
        styles.append(f".c{li}l{{stroke:{lay.colour};stroke-width:1.6}}")
        for k in range(len(s)):
            (x0, y0), (x1, y1) = xy[k]
            items.append((top, float(depth[k]) + 1e-9, f"c{li}l", f"M{x0} {y0}L{x1} {y1}"))
    if len(lay.points):  # dots: zero-length strokes with round caps, ~10 bytes each
        p = np.asarray(lay.points, dtype=np.float64)
        depth = p @ basis[2]
        xy = np.rint(_screen(p, basis, frame, size)).astype(int)
        styles.append(f".c{li}p{{fill:none;stroke:{lay.colour};stroke-linecap:round;"
                      f"stroke-width:{2 * lay.radius:g}}}")
        for k in range(len(p)):
            x, y = xy[k]
            items.append((top, float(depth[k]) + 1e-9, f"c{li}p", f"M{x} {y}h0"))
    return items, styles


def _painted(items: list[tuple[bool, float, str, str]], scale: float) -> list[str]:
    """The SVG elements of ``items``, back to front in slabs of DEPTH_SLAB_PX (a misorder
    within one is invisible at this size) and by class within a slab, so neighbouring faces of
    one shade share a <path>; dots last."""
    slab = DEPTH_SLAB_PX / scale
    items = sorted(items, key=lambda it: (it[0], it[2].endswith("p"),
                                          np.floor(it[1] / slab), it[2]))
    body: list[str] = []
    run_class, run = "", list[str]()  # consecutive paths of one class become one element
    for _, _, cls, text in items:
        if cls != run_class and run:
            body.append(f'<path class="{run_class}" d="{"".join(run)}"/>')
            run = []
        if cls:
            run_class = cls
            run.append(text)
        else:
            run_class = ""
            body.append(text)
    if run:
        body.append(f'<path class="{run_class}" d="{"".join(run)}"/>')
    return body


def _svg(w: int, h: int, title: str, styles: list[str], body: list[str],
         background: bool = True) -> str:
    head = (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" '
            f'viewBox="0 0 {w} {h}" stroke-linejoin="round">')
    tit = f"<title>{escape(title)}</title>" if title else ""
    css = f"<style>path{{stroke-width:.5}}{''.join(styles)}</style>" if styles else ""
    rect = f'<rect width="{w}" height="{h}" fill="#fff"/>' if background else ""
    return head + tit + css + rect + "".join(body) + "</svg>\n"


def grid_quads(grid: np.ndarray) -> np.ndarray:
    """The cells of a regular (r, s, 3) grid of surface points as quads: ((r-1)(s-1), 4, 3)."""
    g = np.asarray(grid, dtype=np.float64)
    a, b, c, d = g[:-1, :-1], g[1:, :-1], g[1:, 1:], g[:-1, 1:]
    return np.stack([a, b, c, d], axis=-2).reshape(-1, 4, 3)
