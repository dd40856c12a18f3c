"""Independent geometry for tests: generalised winding numbers (inside/outside of a closed
triangle mesh) computed directly from the solid angles of its triangles, and the overlap of
triangles with a box by separating axes, without open3d or trimesh's proximity queries."""

from __future__ import annotations

import numpy as np
import trimesh


def winding_numbers(mesh: trimesh.Trimesh, points: np.ndarray, chunk: int = 2_000_000
                    ) -> np.ndarray:
    """(n,) float: the generalised winding number of each point (≈ 1 inside a closed, outward
    mesh, ≈ 0 outside), the sum of the triangles' signed solid angles over 4π (Van Oosterom and
    Strackee's formula)."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.zeros(len(pts))
    per = max(1, chunk // max(1, len(tri)))
    for start in range(0, len(pts), per):
        p = pts[start:start + per]
        a = tri[None, :, 0, :] - p[:, None, :]
        b = tri[None, :, 1, :] - p[:, None, :]
        c = tri[None, :, 2, :] - p[:, None, :]
        la, lb, lc = (np.linalg.norm(v, axis=2) for v in (a, b, c))
        det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        den = (la * lb * lc + np.einsum("ijk,ijk->ij", a, b) * lc
               + np.einsum("ijk,ijk->ij", b, c) * la + np.einsum("ijk,ijk->ij", c, a) * lb)
        out[start:start + per] = np.sum(2 * np.arctan2(det, den), axis=1) / (4 * np.pi)
    return out


def box_frame(box: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box mesh (``trimesh.creation.box`` transformed) as its centre (3,), its axes (3, 3),
    one per row, and its half extents (3,), read from its edges at one vertex."""
    verts = np.asarray(box.vertices)
    centre = verts.mean(axis=0)
    v0 = verts[0]
    dist = np.linalg.norm(verts - v0, axis=1)
    edges: list[np.ndarray] = []
    for j in np.argsort(dist)[1:]:
        e = verts[j] - v0
        if all(abs(np.dot(e, f)) < 1e-9 * np.linalg.norm(e) * np.linalg.norm(f) for f in edges):
            edges.append(e)
        if len(edges) == 3:
            break
    axes = np.array([e / np.linalg.norm(e) for e in edges])
    return centre, axes, np.array([np.linalg.norm(e) / 2 for e in edges])


def fill(box: trimesh.Trimesh, shrink: float, spacing: float) -> np.ndarray:
    """Points on a regular grid filling a box mesh (``trimesh.creation.box`` transformed),
    shrunk by ``shrink`` on every side."""
    centre, axes, halves = box_frame(box)
    half = halves - shrink
    grids = [np.linspace(-h, h, max(2, int(np.ceil(2 * h / spacing)) + 1)) if h > 0 else
             np.zeros(1) for h in half]
    g = np.stack(np.meshgrid(*grids, indexing="ij"), axis=-1).reshape(-1, 3)
    return centre + g @ axes


def triangles_meet_box(triangles: np.ndarray, centre: np.ndarray, axes: np.ndarray,
                       half: np.ndarray) -> np.ndarray:
    """(m,) bool: whether each triangle of ``triangles`` (m, 3, 3) meets the closed box of
    ``centre`` (3,), ``axes`` (3, 3, one per row) and half extents ``half`` (3,), by the
    separating axis theorem (T. Akenine-Möller, "Fast 3D triangle-box overlap testing", 2001):
    they are apart exactly when their projections on one of 13 axes are (the box's three
    face normals, the triangle's normal, and the nine cross products of the box's axes with
    the triangle's edges)."""
    v = (np.asarray(triangles, dtype=np.float64) - centre) @ np.asarray(axes).T  # box frame
    edges = np.roll(v, -1, axis=1) - v
    eye = np.eye(3)
    candidates = [np.broadcast_to(eye[k], (len(v), 3)) for k in range(3)]
    candidates.append(np.cross(edges[:, 0], edges[:, 1]))
    candidates += [np.cross(eye[k], edges[:, j]) for k in range(3) for j in range(3)]
    meets = np.ones(len(v), dtype=bool)
    for axis in candidates:
        p = np.einsum("mij,mj->mi", v, axis)  # the three vertices on the axis
        r = np.abs(axis) @ np.asarray(half, dtype=np.float64)  # the box's reach on it
        meets &= ~((p.min(axis=1) > r) | (p.max(axis=1) < -r))
    return meets


def body_holds_object(mesh: trimesh.Trimesh, body: trimesh.Trimesh, shrink: float) -> bool:
    """Whether any of the solid ``mesh`` lies inside the box ``body`` shrunk by ``shrink``:
    a triangle meets the shrunk box, or the box lies wholly inside the solid (its centre's
    winding number). Exact, where a grid of :func:`fill` points only samples the box, and
    independent of the planner's distance queries."""
    centre, axes, halves = box_frame(body)
    half = np.maximum(halves - shrink, 0.0)
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    reach = np.abs(axes.T) @ half  # the shrunk box's axis-aligned bounds
    near = np.all((hi >= centre - reach) & (lo <= centre + reach), axis=1)
    if triangles_meet_box(tri[near], centre, axes, half).any():
        return True
    return bool(winding_numbers(mesh, centre[None])[0] > 0.5)
