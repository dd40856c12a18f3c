"""Pictures of planned grasps (Fig 10) and the searched contacts (Fig 5), for the report.

Every feasible (object, pair) plan gets a static SVG (:mod:`reports.render`) stacked over one
picture of its object: both fingertip surfaces placed at their contacts (the surface τ(ρ) of
each design in its contact frame, ``c + R τ``), the gripper's rigid bodies closed onto them
(translucent; when the plan was made with a gripper), the contacts, and the contacts of the
feasible lines the planner searched per level (Fig 5: yellow, orange, red). The camera looks
across the object's first grasp: its closing axis runs left to right, the palm is at the top,
turned a little about both so the picture reads as 3-D. The plan is drawn over the object (a
fingertip pressed onto a surface would otherwise vanish into it in a painter's picture), and the
object is drawn once per object, not once per pair.

The interactive view of an object is a plotly figure written beside the report as a script
(``report_data/plans/<key>.js``) that the page loads only when asked, into one shared viewer:
one WebGL context for the whole planning section, whatever the dataset size.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
import pandas as pd

from reports.render import Layer, framing, grid_quads, picture, view_basis
from tipforge import bezier
from tipforge.frames import contact_frame, from_frame, rotation_about
from tipforge.gripper import GripperSpec, grasp_frame

#: Triangles of the object in a picture (decimated beyond): enough for its shape at 360 px.
PICTURE_FACES = 400
#: Points per side of a fingertip surface in a picture.
PICTURE_TIP_GRID = 6
#: Triangles of the object in its interactive view.
VIEWER_FACES = 600
#: Searched contacts per level in the interactive view.
VIEWER_SEARCHED = 100
#: Searched contacts drawn per level (thinned evenly beyond).
PICTURE_SEARCHED = 25
#: Camera turn away from the grasp's lateral axis (radians): about the approach axis, then up.
VIEW_TURN = (np.radians(28.0), np.radians(22.0))
COLOURS = {"object": "#c8c8c8", "tip_a": "#1f77b4", "tip_b": "#d62728", "gripper": "#4d4d4d",
           "contact": "#111111"}
LEVEL_COLOURS = ("#f2c500", "#f28500", "#d62728")


def decimated(vertices: np.ndarray, faces: np.ndarray, limit: int
              ) -> tuple[np.ndarray, np.ndarray]:
    """A mesh with at most ``limit`` triangles (open3d's quadric decimation beyond)."""
    if len(faces) <= limit:
        return np.asarray(vertices, dtype=np.float64), np.asarray(faces)
    import open3d as o3d

    m = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(np.asarray(vertices)),
                                  o3d.utility.Vector3iVector(np.asarray(faces)))
    m = m.simplify_quadric_decimation(target_number_of_triangles=int(limit))
    return np.asarray(m.vertices), np.asarray(m.triangles)


def _thin(points: np.ndarray, limit: int) -> np.ndarray:
    step = max(1, int(np.ceil(len(points) / limit)))
    return points[::step]


def box_quads(box: Any) -> np.ndarray:
    """The six faces of a box mesh as outward-wound quads: (6, 4, 3) float."""
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    out = []
    for facet, normal in zip(box.facets, box.facets_normal, strict=True):
        corners = np.unique(f[facet].ravel())
        p = v[corners]
        centre = p.mean(axis=0)
        e1 = p[0] - centre
        e2 = np.cross(normal, e1)
        order = np.argsort(np.arctan2((p - centre) @ e2, (p - centre) @ e1))
        out.append(p[order])  # counter-clockwise about the outward normal
    return np.array(out)


def fingertip_grid(design: Any, centre: np.ndarray, other: np.ndarray, pointing: np.ndarray,
                   resolution: int = PICTURE_TIP_GRID) -> np.ndarray:
    """A fingertip's surface at its contact ``centre``, facing the other finger's contact
    ``other`` (its frame is its finger's, :func:`tipforge.frames.finger_frames`), in world
    coordinates: (r, r, 3) float."""
    local = bezier.discretise(design.control, (resolution, resolution))
    frame = contact_frame(np.asarray(centre) - np.asarray(other), pointing)
    return from_frame(local, centre, frame).reshape(resolution, resolution, 3)


def _on_c1(row: Any) -> tuple[str, str]:
    """The fingertips on c1 and on c2 (``swapped``: tip_a is on c2)."""
    return (row.tip_b, row.tip_a) if row.swapped else (row.tip_a, row.tip_b)


def pair_layers(row: Any, designs: dict[str, Any], gripper: GripperSpec | None,
                searched: pd.DataFrame | None) -> list[Layer]:
    """The layers of one plan drawn over its object's picture, in millimetres: the gripper's
    rigid bodies (translucent), both fingertips at their contacts, the searched contacts per
    level and the two contacts."""
    c1, c2 = np.asarray(row.c1), np.asarray(row.c2)
    t = np.asarray(row.pointing)
    on1, on2 = _on_c1(row)
    layers = []
    if gripper is not None:
        grasp = SimpleNamespace(c1=c1, c2=c2, pointing=t, tip=designs[on1].tip,
                                standoff1=gripper.standoff(designs[on1]),
                                standoff2=gripper.standoff(designs[on2]))
        boxes = [box_quads(b) for b in gripper.bodies(grasp)]
        layers.append(Layer(COLOURS["gripper"], faces=np.concatenate(boxes) * 1e3,
                            opacity=0.35, label=f"gripper {gripper.name}", closed=True,
                            overlay=True))
    first, second = ("tip_b", "tip_a") if row.swapped else ("tip_a", "tip_b")
    for name, c, o, colour in ((on1, c1, c2, COLOURS[first]), (on2, c2, c1, COLOURS[second])):
        grid = fingertip_grid(designs[name], c, o, t) * 1e3
        layers.append(Layer(colour, faces=grid_quads(grid), label=f"fingertip {name}",
                            overlay=True))
    if searched is not None and len(searched):
        for _, grp in searched.groupby("level"):
            level = int(grp.level.iloc[0])
            q = _thin(np.stack(list(grp.point.to_numpy())), PICTURE_SEARCHED) * 1e3
            layers.append(Layer(LEVEL_COLOURS[(level - 1) % 3], points=q, radius=1.3,
                                label=f"searched, level {level}", overlay=True))
    layers.append(Layer(COLOURS["contact"], points=np.array([c1, c2]) * 1e3, radius=3.0,
                        label="contacts", overlay=True))
    return layers


def grasp_view(row: Any) -> np.ndarray:
    """The camera across a plan's grasp (:func:`reports.render.view_basis`)."""
    pose = grasp_frame(np.asarray(row.c1), np.asarray(row.c2), np.asarray(row.pointing))
    lateral, approach, _ = pose.rotation.T
    turn = rotation_about(approach, VIEW_TURN[0])
    direction = turn @ lateral
    tilt = rotation_about(np.cross(direction, approach), VIEW_TURN[1])
    return view_basis(tilt @ direction, -approach)


@dataclass(frozen=True)
class ObjectPictures:
    """An object's picture and one transparent picture per plan to stack over it, all with one
    camera (across the first plan's grasp) and one framing (the object and every plan's
    fingertips), so the object is drawn once however many pairs there are."""

    object_svg: str
    pair_svgs: dict[str, str]


def object_pictures(mesh: Any, obj: str, rows: pd.DataFrame, designs: dict[str, Any],
                    gripper: GripperSpec | None, searched: pd.DataFrame | None
                    ) -> ObjectPictures:
    """The pictures of one object's feasible plans (``mesh``: the object's trimesh)."""
    plans = list(rows.itertuples())
    basis = grasp_view(plans[0])
    v, f = decimated(mesh.vertices, mesh.faces, PICTURE_FACES)
    closed = bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)
    body = Layer(COLOURS["object"], faces=v[f] * 1e3, label="object", closed=closed)
    overlays = {r.pair: pair_layers(r, designs, gripper, None if searched is None else
                                    searched[searched.pair == r.pair]) for r in plans}
    tips = [lay.faces.reshape(-1, 3) for layers in overlays.values() for lay in layers
            if lay.label.startswith("fingertip")]
    frame = framing(np.concatenate([v * 1e3, *tips]), basis)
    pairs: dict[str, str] = {}
    for r in plans:
        labels = ", ".join(lay.label for lay in overlays[r.pair])
        pairs[str(r.pair)] = picture(overlays[r.pair], basis, frame, background=False,
                                title=f"{obj} × {r.pair}: RMS {r.rms_mm:.3f} mm ({labels})")
    return ObjectPictures(object_svg=picture([body], basis, frame, title=obj), pair_svgs=pairs)


def viewer_figure(mesh: Any, obj: str, rows: pd.DataFrame, designs: dict[str, Any],
                  searched: pd.DataFrame | None) -> dict[str, Any]:
    """The interactive plotly figure of one object (as a JSON-ready dict): its surface, every
    feasible pair's fingertips at their contacts (one legend group per pair, the first shown),
    and the first pair's searched contacts per level.

    The traces are written as plotly's JSON directly: ``plotly.graph_objects`` validates every
    property on assignment, which took half of a 100-object report's build here (35 of 75 s).
    Passed through ``go.Figure`` the dict comes back unchanged but for the default template
    that plotly adds and the page holds once (a test asserts it)."""
    v, f = decimated(mesh.vertices, mesh.faces, VIEWER_FACES)
    v = np.round(v * 1e3, 1)  # 0.1 mm: finer than the picture can show, a third of the bytes
    # plain lists of rounded numbers: plotly would send numpy arrays as base64 float64
    data: list[dict[str, Any]] = [{
        "type": "mesh3d", "x": v[:, 0].tolist(), "y": v[:, 1].tolist(), "z": v[:, 2].tolist(),
        "i": f[:, 0].tolist(), "j": f[:, 1].tolist(), "k": f[:, 2].tolist(),
        "color": "lightgrey", "opacity": 0.6, "name": obj, "hoverinfo": "name"}]
    for j, r in enumerate(rows.itertuples()):
        on1, on2 = _on_c1(r)
        visible: bool | str = True if j == 0 else "legendonly"
        first, second = ("tip_b", "tip_a") if r.swapped else ("tip_a", "tip_b")
        for name, c, o, role in ((on1, r.c1, r.c2, first), (on2, r.c2, r.c1, second)):
            grid = np.round(fingertip_grid(designs[name], np.asarray(c), np.asarray(o),
                                           np.asarray(r.pointing), 7) * 1e3, 1)
            colour = COLOURS[role]
            data.append({"type": "surface", "x": grid[:, :, 0].tolist(),
                         "y": grid[:, :, 1].tolist(), "z": grid[:, :, 2].tolist(),
                         "showscale": False, "colorscale": [[0, colour], [1, colour]],
                         "opacity": 0.9, "name": f"{r.pair}: fingertip {name}",
                         "legendgroup": r.pair, "showlegend": True, "visible": visible})
        ends = np.round(np.array([r.c1, r.c2]) * 1e3, 2)
        data.append({"type": "scatter3d", "x": ends[:, 0].tolist(), "y": ends[:, 1].tolist(),
                     "z": ends[:, 2].tolist(), "mode": "markers+lines",
                     "marker": {"size": 4, "color": "black"}, "legendgroup": r.pair,
                     "name": f"{r.pair}: contacts ({r.rms_mm:.3f} mm)", "visible": visible})
    if searched is not None and len(rows):
        first = rows.iloc[0].pair
        for level, grp in searched[searched.pair == first].groupby("level"):
            q = np.round(_thin(np.stack(list(grp.point.to_numpy())), VIEWER_SEARCHED) * 1e3, 1)
            data.append({"type": "scatter3d", "x": q[:, 0].tolist(), "y": q[:, 1].tolist(),
                         "z": q[:, 2].tolist(), "mode": "markers",
                         "marker": {"size": 2, "color": LEVEL_COLOURS[(int(level) - 1) % 3]},
                         "name": f"searched, level {level} ({first})",
                         "visible": "legendonly"})
    # no template: the page holds plotly's once (reports.page.without_template)
    layout = {"title": {"text": f"{obj}: planned grasps (mm)"},
              "height": 620, "scene": {"aspectmode": "data"},
              "margin": {"l": 0, "r": 0, "t": 40, "b": 0}}
    return {"data": data, "layout": layout}

