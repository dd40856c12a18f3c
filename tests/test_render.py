"""The report's static 3-D pictures: projection, painter's order, culling, framing, and the
fingertips placed where the planner put them."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from reports import grasps
from reports.render import Layer, framing, grid_quads, picture, view_basis
from tipforge import bezier
from tipforge.contact import TipShape
from tipforge.fingertip import flat
from tipforge.frames import contact_frame, finger_frames


def _paths(svg: str) -> list[tuple[str, str]]:
    return re.findall(r'<path class="([^"]+)" d="([^"]+)"/>', svg)


def test_view_basis_is_a_rotation_looking_along_the_direction():
    b = view_basis([1.0, 2.0, -0.5], [0.0, 0.0, 1.0])
    assert np.allclose(b @ b.T, np.eye(3)) and np.isclose(np.linalg.det(b), 1.0)
    d = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    assert np.allclose(b[2], -d)  # the third row points at the viewer
    assert b[1] @ [0, 0, 1] > 0  # up stays up
    assert np.allclose(view_basis([0, 0, 1], [0, 0, 1]) @ view_basis([0, 0, 1], [0, 0, 1]).T,
                       np.eye(3))  # up along the view still gives a rotation


def test_painter_draws_the_near_square_last_and_culls_back_faces():
    far = np.array([[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]], dtype=float)
    near = far + np.array([0.5, 0.5, 1.0])
    basis = view_basis([0, 0, -1], [0, 1, 0])  # looking down -z: larger z is nearer
    svg = picture([Layer("#ff0000", faces=near), Layer("#0000ff", faces=far)], basis)
    order = [cls[:2] for cls, _ in _paths(svg)]
    assert order == ["c1", "c0"]  # the far (blue, layer 1) square first
    box = trimesh.creation.box(extents=[1, 1, 1])
    tris = np.asarray(box.vertices)[np.asarray(box.faces)]
    culled = picture([Layer("#888888", faces=tris, closed=True)], basis)
    drawn = sum(d.count("z") for _, d in _paths(culled))
    assert drawn == 2  # only the two triangles of the face towards the viewer
    both = picture([Layer("#888888", faces=tris)], basis)
    assert sum(d.count("z") for _, d in _paths(both)) == 12


def test_framing_fits_the_points_and_overlays_line_up():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3)) * [30, 10, 5]
    basis = view_basis([0.3, -1, 0.2], [0, 0, 1])
    frame = framing(pts, basis, (360, 280), margin=0.05)
    q = pts @ basis.T
    x = 180 + (q[:, 0] - frame.mid[0]) * frame.scale
    y = 140 - (q[:, 1] - frame.mid[1]) * frame.scale
    assert x.min() >= 18 - 1e-6 and x.max() <= 342 + 1e-6
    assert y.min() >= 14 - 1e-6 and y.max() <= 266 + 1e-6
    assert np.isclose(max(x.max() - x.min(), (y.max() - y.min()) * 324 / 252), 324)
    dot = Layer("#000000", points=pts[:1])
    a = picture([dot], basis, frame, background=False)
    b = picture([dot, Layer("#ff0000", points=pts[1:2])], basis, frame)
    first = r'class="c0p" d="M(\d+) (\d+)h0"'
    assert re.search(first, a).groups() == re.search(first, b).groups()
    assert "<rect" not in a and "<rect" in b


def test_grid_quads_cover_the_grid():
    g = np.stack(np.meshgrid(np.arange(4.0), np.arange(3.0), indexing="ij"), -1)
    g = np.concatenate([g, np.zeros((4, 3, 1))], -1)
    q = grid_quads(g)
    assert q.shape == (6, 4, 3)
    area = 0.5 * np.linalg.norm(np.cross(q[:, 2] - q[:, 0], q[:, 3] - q[:, 1]), axis=1)
    assert np.allclose(area, 1.0)


def test_fingertip_is_placed_in_its_finger_frame():
    tip = TipShape()
    d = flat(tip)
    d.control[:, :, 2] = 0.002  # a flat pad raised 2 mm in its frame
    c, n, t = np.array([0.1, 0.0, 0.05]), np.array([0.0, 1.0, 0.0]), np.array([0, 0, 1.0])
    other = c - 0.03 * n  # the other finger's contact, across the object along -n
    g = grasps.fingertip_grid(d, c, other, t, resolution=5)
    r = contact_frame(n, t)
    assert np.allclose(r, finger_frames(c, other, t)[0])
    local = (g.reshape(-1, 3) - c) @ r
    assert np.allclose(local[:, 2], 0.002)  # heights along Z^F, towards the other finger
    assert np.allclose(local[:, :2].min(axis=0), [-tip.width / 2, -tip.length / 2])
    assert np.allclose(g.reshape(-1, 3)[:, 1], c[1] - 0.002)  # into the object, away from n
    assert np.allclose(bezier.evaluate(d.control, np.array([0.5]), np.array([0.5]))[0, :2], 0)


def test_a_plan_picture_names_its_parts_and_escapes_text():
    mesh = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    tip = TipShape()
    designs = {"flat": flat(tip)}
    row = SimpleNamespace(object="<b>x</b>", pair="flat-flat", tip_a="flat", tip_b="flat",
                          swapped=False, c1=[0.02, 0, 0], c2=[-0.02, 0, 0], n1=[1.0, 0, 0],
                          n2=[-1.0, 0, 0], pointing=[0, 0, -1.0], rms_mm=0.1)
    import pandas as pd

    pics = grasps.object_pictures(mesh, row.object, pd.DataFrame([vars(row)]), designs, None,
                                  None)
    svg = pics.pair_svgs["flat-flat"]
    assert "<b>" not in svg and "&lt;b&gt;" in svg
    assert "fingertip flat" in svg and "contacts" in svg
    assert svg.count("M") > 50 and pics.object_svg.count("z") >= 6
    with pytest.raises(KeyError):
        grasps.object_pictures(mesh, "x", pd.DataFrame([{**vars(row), "tip_a": "I"}]),
                               designs, None, None)


def test_the_viewer_figure_is_plotlys_own_json():
    """The interactive view is written as plotly's JSON without plotly's validating objects:
    passed through ``go.Figure`` (which refuses an unknown property and fills what it
    coerces) the dict comes back equal but for the template the page holds once, for a
    shown and a hidden pair, a swapped grasp and the searched contacts of two levels."""
    import json

    import pandas as pd
    import plotly.graph_objects as go

    box = trimesh.creation.box(extents=[0.04, 0.05, 0.06])
    tip = flat(TipShape())
    rows = pd.DataFrame({
        "pair": ["flat-flat", "I-flat"], "tip_a": ["flat", "I"], "tip_b": ["flat", "flat"],
        "swapped": [False, True], "c1": [[0.02, 0.0, 0.0], [0.0, 0.025, 0.0]],
        "c2": [[-0.02, 0.0, 0.0], [0.0, -0.025, 0.0]],
        "pointing": [[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]], "rms_mm": [0.1, 0.25]})
    searched = pd.DataFrame({"pair": ["flat-flat"] * 3, "level": [1, 1, 2],
                             "point": [[0.02, 0.0, 0.0], [0.02, 0.001, 0.0], [0.02, 0.0, 0.01]]})
    fig = grasps.viewer_figure(box, "box", rows, {"flat": tip, "I": tip}, searched)
    assert [t["type"] for t in fig["data"]] == ["mesh3d"] + ["surface", "surface",
                                                           "scatter3d"] * 2 + ["scatter3d"] * 2
    assert [t.get("visible") for t in fig["data"][1:7]] == [True] * 3 + ["legendonly"] * 3
    from reports.page import without_template

    assert without_template(json.loads(go.Figure(fig).to_json())) == json.loads(json.dumps(fig))
