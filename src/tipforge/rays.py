"""The one ray-casting engine: Embree through open3d's ``RaycastingScene``.

Embree intersects in single precision; every hit is then recomputed in double precision on the
triangle Embree reported (Möller-Trumbore), so contacts are exact to float64 rounding and a
rigid motion of the scene moves them rigidly. Face normals are taken from the mesh in float64 and
oriented against the ray: the outermost hit of a ray coming from outside sees the outside of
the surface, so its outward normal faces the ray origin whatever the winding of the face (a scan
with inconsistently wound faces still gets outward contact normals). Meshes need not be
watertight: a ray that misses reports no hit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from tipforge.checks import FloatArray, check_points
from tipforge.sampling import check_mesh


@dataclass(frozen=True)
class LineHits:
    """The two outermost intersections of lines with a mesh.

    Attributes
    ----------
    hit : (n,) bool — both ends hit the mesh
    c1, c2 : (n, 3) float — outermost points along +d and along -d
    n1, n2 : (n, 3) float — their outward unit face normals (oriented against the ray)
    face1, face2 : (n,) int — the faces hit (-1 where missed)
    """

    hit: np.ndarray
    c1: FloatArray
    c2: FloatArray
    n1: FloatArray
    n2: FloatArray
    face1: np.ndarray
    face2: np.ndarray


#: Rays per inside test (an odd count: open3d's majority vote of ray parities).
INSIDE_RAYS = 3


class RayScene:
    """A mesh prepared for ray casting (build once per object)."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        import open3d

        o3d: Any = open3d  # its stubs do not type Tensor's numpy constructor
        check_mesh(mesh)
        self.vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self.faces = np.asarray(mesh.faces, dtype=np.int64)
        self.face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
        self.centre = self.vertices.mean(axis=0)
        self.radius = float(np.max(np.linalg.norm(self.vertices - self.centre, axis=1)))
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(o3d.core.Tensor(self.vertices.astype(np.float32)),
                                  o3d.core.Tensor(self.faces.astype(np.uint32)))
        self._o3d = o3d

    def first_hits(self, origins: ArrayLike, directions: ArrayLike
                   ) -> tuple[np.ndarray, FloatArray, FloatArray]:
        """First hit of each ray: (face or -1, point (n, 3), outward normal (n, 3))."""
        o = check_points(origins, "ray origins")
        d = check_points(directions, "ray directions")
        rays = np.concatenate([o, d], axis=1).astype(np.float32)
        ans = self._scene.cast_rays(self._o3d.core.Tensor(rays))
        t32 = ans["t_hit"].numpy().astype(np.float64)
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t32)
        face = np.where(hit, prim, -1)
        points = np.full_like(o, np.nan)
        normals = np.full_like(o, np.nan)
        k = np.flatnonzero(hit)
        if len(k):
            tri = self.vertices[self.faces[face[k]]]
            t = _ray_triangle_t(o[k], d[k], tri)
            t = np.where(np.isfinite(t), t, t32[k])
            points[k] = o[k] + t[:, None] * d[k]
            nrm = self.face_normals[face[k]]
            flip = np.sum(nrm * d[k], axis=1) > 0
            normals[k] = np.where(flip[:, None], -nrm, nrm)
        return face, points, normals

    def outermost(self, centres: ArrayLike, directions: ArrayLike) -> LineHits:
        """The two outermost intersections of the lines ``centre + s·d``: rays cast from beyond
        the mesh's bounding sphere at both ends, towards each other."""
        g = check_points(centres, "line centres")
        d = check_points(directions, "line directions")
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        far = 2.0 * (self.radius + float(np.max(np.linalg.norm(g - self.centre, axis=1))))
        f1, c1, n1 = self.first_hits(g + far * d, -d)
        f2, c2, n2 = self.first_hits(g - far * d, d)
        return LineHits(hit=(f1 >= 0) & (f2 >= 0), c1=c1, c2=c2, n1=n1, n2=n2, face1=f1,
                        face2=f2)


    def distance(self, points: ArrayLike) -> FloatArray:
        """(n,) float: unsigned distance from each point to the mesh's triangles (Embree's
        closest-point query, single precision: about 1e-8 m at object scale)."""
        p = check_points(points, "query points")
        ans = self._scene.compute_distance(self._o3d.core.Tensor(p.astype(np.float32)))
        return np.asarray(ans.numpy(), dtype=np.float64)

    def inside(self, points: ArrayLike) -> np.ndarray:
        """(n,) bool: which points are inside the solid, by the parity of the crossings of
        ``INSIDE_RAYS`` rays in different directions, the majority deciding (Embree; meaningful
        for watertight meshes only): one ray that meets an edge or a vertex exactly counts a
        crossing twice or not at all, three rarely do so together."""
        p = check_points(points, "query points")
        ans = self._scene.compute_occupancy(self._o3d.core.Tensor(p.astype(np.float32)),
                                            nsamples=INSIDE_RAYS)
        return np.asarray(ans.numpy() > 0.5)

    def crossings(self, centres: ArrayLike, directions: ArrayLike) -> LineCrossings:
        """Every intersection of the lines ``centre + s·d`` with the mesh, ordered along ``+d``,
        each hit recomputed in double precision on its triangle. A crossing's outward normal is
        its face normal oriented by parity (a line that enters the solid at its first crossing
        along ``+d`` leaves it at the second, ...), so a scan's winding does not matter; a line
        with an odd number of crossings (a hole of a non-watertight mesh on its way, or a
        tangent hit) has no parity and is marked ``closed = False``."""
        g = check_points(centres, "line centres")
        d = check_points(directions, "line directions")
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        far = 2.0 * (self.radius + float(np.max(np.linalg.norm(g - self.centre, axis=1))))
        origins = g - far * d
        rays = np.concatenate([origins, d], axis=1).astype(np.float32)
        ans = self._scene.list_intersections(self._o3d.core.Tensor(rays))
        splits = ans["ray_splits"].numpy().astype(np.int64)
        line = np.repeat(np.arange(len(g)), np.diff(splits))
        face = ans["primitive_ids"].numpy().astype(np.int64)
        t32 = ans["t_hit"].numpy().astype(np.float64)
        tri = self.vertices[self.faces[face]]
        t = _ray_triangle_t(origins[line], d[line], tri)
        t = np.where(np.isfinite(t), t, t32)
        # a line through an edge or a vertex of the mesh meets two or more triangles at one
        # point: one crossing
        order = np.lexsort((t, line))
        line, face, t = line[order], face[order], t[order]
        dup = np.zeros(len(t), dtype=bool)
        dup[1:] = (line[1:] == line[:-1]) & (np.abs(t[1:] - t[:-1]) <= 1e-9 * far)
        line, face, t = line[~dup], face[~dup], t[~dup]
        points = origins[line] + t[:, None] * d[line]
        count = np.bincount(line, minlength=len(g))
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        rank = np.arange(len(line)) - start[line]
        entering = (rank % 2) == 0
        nrm = self.face_normals[face]
        facing = np.sum(nrm * d[line], axis=1)
        # outward normal: against +d where the line enters the solid, along +d where it leaves
        flip = np.where(entering, facing > 0, facing < 0)
        normals = np.where(flip[:, None], -nrm, nrm)
        return LineCrossings(line=line, s=t - far, points=points, normals=normals,
                             entering=entering, count=count,
                             closed=(count % 2) == 0)


@dataclass(frozen=True)
class LineCrossings:
    """All intersections of lines with a mesh, ordered along each line.

    Attributes
    ----------
    line : (m,) int — the line of each crossing (sorted)
    s : (m,) float — its position along the line from the line's centre, along ``+d``
    points, normals : (m, 3) float — the crossing and its outward face normal (by parity)
    entering : (m,) bool — the line enters the solid there (going along ``+d``)
    count : (n,) int — crossings per line
    closed : (n,) bool — an even number of crossings: entering and leaving alternate
    """

    line: np.ndarray
    s: FloatArray
    points: FloatArray
    normals: FloatArray
    entering: np.ndarray
    count: np.ndarray
    closed: np.ndarray


def _ray_triangle_t(o: FloatArray, d: FloatArray, tri: FloatArray) -> FloatArray:
    """Möller-Trumbore in float64: ray parameter of each ray's hit with its triangle, NaN where
    the ray misses it (then the caller keeps Embree's single-precision value)."""
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.sum(e1 * p, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = o - tri[:, 0]
        u = np.sum(s * p, axis=1) * inv
        q = np.cross(s, e1)
        v = np.sum(d * q, axis=1) * inv
        t = np.sum(e2 * q, axis=1) * inv
    tol = 1e-6  # barycentric slack: Embree's float32 hit may sit on an edge
    ok = (np.abs(det) > 0) & (u >= -tol) & (v >= -tol) & (u + v <= 1 + tol)
    return np.where(ok, t, np.nan)
