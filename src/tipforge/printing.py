"""Printable fingertips (the paper's Fig 8): a design's Bézier surface on a soft pad and a rigid
base with a mounting slot, as a watertight solid, exported for the printer in millimetres."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tipforge import bezier
from tipforge.atomic import write_bytes
from tipforge.contact import TipShape
from tipforge.errors import TipforgeError
from tipforge.fingertip import Design
from tipforge.fingertip_sqp import MM


class PrintingError(TipforgeError):
    """A printable solid that cannot be made from the given design or base."""


@dataclass(frozen=True)
class BaseSpec:
    """The printed fingertip below its contact surface (metres; Fig 8 of the paper).

    The solid is, from the top: the designed surface; the soft pad, at least ``pad_thickness``
    thick under the surface's deepest point; a base block ``base_thickness`` thick; and a
    mounting slot cut across the base's underside along X^F (``slot_width`` wide along Y^F,
    ``slot_depth`` deep) that slides onto the gripper's finger. The defaults suit a finger
    blade about 8 mm wide; a user changes them for their gripper.
    """

    pad_thickness: float = 0.003
    base_thickness: float = 0.006
    slot_width: float = 0.008
    slot_depth: float = 0.003
    #: Surface triangulation (points per side): 48 gives 0.43 mm facets on a 20 mm pad, a
    #: chord error below 10 µm on the training designs, under a printer's 0.1 mm resolution.
    resolution: int = 48

    def __post_init__(self) -> None:
        for name in ("pad_thickness", "base_thickness", "slot_width", "slot_depth"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and np.isfinite(v) and v > 0):
                raise PrintingError(f"Expected base {name} > 0 metres, got {v!r}")
        if self.slot_depth >= self.base_thickness:
            raise PrintingError(f"Expected the slot ({self.slot_depth * MM:g} mm deep) to be "
                                 f"shallower than the base ({self.base_thickness * MM:g} mm)")
        if int(self.resolution) < 4:
            raise PrintingError(f"Expected a surface resolution ≥ 4, got {self.resolution!r}")


def _grid_faces(rows: int, cols: int, offset: int, flip: bool) -> np.ndarray:
    i, j = np.meshgrid(np.arange(rows - 1), np.arange(cols - 1), indexing="ij")
    a = (i * cols + j).reshape(-1) + offset
    b, c, d = a + 1, a + cols, a + cols + 1
    tri = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
    return tri[:, ::-1] if flip else tri


def solid(design: Design, tip: TipShape | None = None, base: BaseSpec | None = None) -> Any:
    """The design as a printable solid (``trimesh.Trimesh``, metres, contact frame).

    The contact surface is the top (its outward normals along +Z^F, towards the object); the
    mesh is watertight, consistently wound, of positive volume, and its top vertices lie on the
    Bézier surface. The mounting slot is cut by manifold3d.
    """
    import trimesh

    tip = tip or design.tip
    base = base or BaseSpec()
    r = int(base.resolution)
    u, v = bezier.grid_parameters((r, r))
    top = bezier.evaluate(design.control, u, v)            # (r*r, 3), index (i along u=y, j=x)
    z_bottom = float(top[:, 2].min()) - base.pad_thickness - base.base_thickness
    bottom = top.copy()
    bottom[:, 2] = z_bottom
    n = r * r
    # boundary loop of the grid, counter-clockwise seen from +z: indices i (y) and j (x)
    ring = ([(0, j) for j in range(r)] + [(i, r - 1) for i in range(1, r)]
            + [(r - 1, j) for j in range(r - 2, -1, -1)] + [(i, 0) for i in range(r - 2, 0, -1)])
    loop = np.array([i * r + j for i, j in ring])
    nxt = np.roll(loop, -1)
    sides = np.concatenate([np.stack([loop, nxt, nxt + n], 1), np.stack([loop, nxt + n, loop + n],
                                                                          1)])
    faces = np.concatenate([_grid_faces(r, r, 0, flip=False), _grid_faces(r, r, n, flip=True),
                            sides])
    body = trimesh.Trimesh(np.concatenate([top, bottom]), faces, process=True)
    if body.volume < 0:
        body.invert()
    slot = trimesh.creation.box(extents=[tip.width * 1.5, base.slot_width, 2 * base.slot_depth])
    slot.apply_translation([0.0, 0.0, z_bottom])
    out = trimesh.boolean.difference([body, slot], engine="manifold")
    if not (out.is_watertight and out.is_winding_consistent and out.volume > 0):
        raise PrintingError("the fingertip solid is not a closed, consistently oriented body")
    return out


def _millimetres(mesh: Any) -> Any:
    scaled = mesh.copy()
    scaled.apply_scale(MM)
    return scaled


def export_stl(mesh: Any, path: str | Path) -> Path:
    """Write a binary STL in millimetres (the unit slicers assume), atomically; returns the path."""
    return write_bytes(path, _millimetres(mesh).export(file_type="stl"))


def export_3mf(mesh: Any, path: str | Path, name: str = "fingertip") -> Path:
    """Write a 3MF (3D Manufacturing Format core spec, trimesh's writer) in millimetres,
    atomically; returns the path. ``name`` names the object in the file."""
    scaled = _millimetres(mesh)
    scaled.metadata["name"] = name
    return write_bytes(path, scaled.export(file_type="3mf"))


def write_printables(folder: str | Path, name: str, design: Design) -> list[Path]:
    """``folder/<name>.stl`` and ``.3mf`` (millimetres) of a fingertip's solid, for the
    printer."""
    mesh = solid(design)
    out = [Path(folder) / f"{name}.stl", Path(folder) / f"{name}.3mf"]
    export_stl(mesh, out[0])
    export_3mf(mesh, out[1], name=f"fingertip {name}")
    return out
