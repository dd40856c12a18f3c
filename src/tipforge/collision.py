"""The certified collision check of boxes against an object: what :func:`tipforge.gripper.
collision_free` asks of the gripper's rigid bodies, each a box (Section V: "the hand
reachability can be ensured").

A box is free when no part of the object lies inside it shrunk by ``tolerance``. The check is
certified, not sampled: each box's surface is covered by square cells, and the unsigned distance
from a cell's centre to the mesh (open3d's ``RaycastingScene``) either exceeds the cell's
circumradius (no triangle crosses the cell) or the cell is split, down to ``CELL_MIN``; a cell
that still touches the mesh is a collision. No triangle crossing a box's surface and no mesh
vertex inside it means no triangle inside it, and a box that reaches outside the bounding sphere
without crossing the surface is outside the solid. So a rejected box has the object within
``tolerance`` - ``CELL_MIN`` of it, and an accepted one has nothing of the object inside it
beyond ``tolerance``. Whether a cell lies inside the solid is asked only of cells that no
triangle crosses (the whole cell is then on one side, and its centre at least its circumradius
from the surface, where a ray's parity is well defined).

One verdict: the clearance (:func:`boxes_free` with ``clearance_of``) refines further only
cells already settled as free of triangles, and asks nothing more of them, so a search that
certifies verdicts alone and a final check that also resolves the clearance accept exactly the
same grasps (tests/test_gripper.py holds it on random grasps). Before the cells, a box that
holds a point of the object's surface (a vertex or a face centroid) strictly inside it shrunk
is rejected at once: such a point is a collision by the definition above, so this filter only
saves work (a palm through the object is found without refining any cell).

The check needs no watertight mesh: on a scan with holes it certifies that no triangle is inside
a box (a finger may pass through a hole of the scan, as it would through a hole of the real
object).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tipforge.checks import FloatArray
from tipforge.rays import RayScene

#: Finest cell of the certified collision check: a cell whose circumradius is below this and
#: that still lies within it of the mesh counts as a collision. 0.25 mm, a quarter of the
#: default 1 mm tolerance: a rejected grasp has the object within 0.75 mm of a body.
CELL_MIN = 0.00025
#: Cell edge of the first pass over each body's surface (refined where the mesh is near).
CELL_START = 0.008
#: The clearance is resolved to ``CELL_MIN`` where the object comes within this distance of a
#: body (1 cm: nearer than that a user reads the number); farther out it is a lower bound
#: within a factor of two.
CLEARANCE_HORIZON = 0.010


class ObjectDistance:
    """An object prepared for the collision check: its triangles for distance queries, one
    vertex per connected component of the mesh, and its bounding box and sphere."""

    def __init__(self, rays: RayScene, watertight: bool,
                 probes: FloatArray | None = None) -> None:
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        self.rays = rays
        faces = rays.faces
        n = len(rays.vertices)
        edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        used = np.zeros(n, dtype=bool)
        used[faces.reshape(-1)] = True
        first = np.unique(label[used], return_index=True)[1]
        #: one vertex of each connected component of the surface: a component that crosses no
        #: box face is inside the box exactly when this vertex is
        self.representatives = rays.vertices[np.flatnonzero(used)[first]]
        self.lo, self.hi = rays.vertices.min(axis=0), rays.vertices.max(axis=0)
        #: a closed surface: a point inside it (by ray parity) is inside the solid, which
        #: rejects a deeply colliding body at its first cells
        self.watertight = bool(watertight)
        self.centre = rays.centre
        self.radius = rays.radius
        #: points on the surface (its vertices and face centroids, and any ``probes`` given):
        #: one strictly inside a shrunk body is a collision, found without the cells
        tri = rays.vertices[faces]
        extra = [] if probes is None else [np.asarray(probes, dtype=np.float64).reshape(-1, 3)]
        every = np.concatenate([rays.vertices[used], tri.mean(axis=1), *extra])
        # a deep collision holds many of them: a spread subset finds it at a bounded cost
        self.probes = np.ascontiguousarray(every[::max(1, -(-len(every) // PROBE_MAX))])

    def box_distance(self, points: FloatArray) -> FloatArray:
        """(n,) float: distance from points to the object's axis-aligned bounding box (a lower
        bound of their distance to the object; 0 inside the box)."""
        out = np.maximum(np.maximum(self.lo - points, points - self.hi), 0.0)
        return np.asarray(np.linalg.norm(out, axis=1))


def _face_cells(halves: FloatArray, cell: float
                ) -> tuple[np.ndarray, FloatArray, FloatArray, FloatArray]:
    """Square-ish cells of edge at most ``cell`` covering the surfaces of boxes of half extents
    ``halves`` (k, 3), in each box's frame: the box of each cell (n,), its centre (n, 3) and its
    two in-plane half-size vectors (n, 3) each."""
    owner_l, centre_l, hu_l, hv_l = [], [], [], []
    k = len(halves)
    for axis in range(3):
        i, j = [a for a in range(3) if a != axis]
        ni = np.maximum(1, np.ceil(2 * halves[:, i] / cell)).astype(np.int64)
        nj = np.maximum(1, np.ceil(2 * halves[:, j] / cell)).astype(np.int64)
        si, sj = halves[:, i] / ni, halves[:, j] / nj       # half-sizes of the cells
        count = ni * nj
        box = np.repeat(np.arange(k), count)
        local = np.arange(int(count.sum())) - np.repeat(np.cumsum(count) - count, count)
        gi, gj = local // nj[box], local % nj[box]
        for side in (-1.0, 1.0):
            c = np.zeros((len(box), 3))
            c[:, axis] = side * halves[box, axis]
            c[:, i] = -halves[box, i] + si[box] * (2 * gi + 1)
            c[:, j] = -halves[box, j] + sj[box] * (2 * gj + 1)
            u, v = np.zeros((len(box), 3)), np.zeros((len(box), 3))
            u[:, i], v[:, j] = si[box], sj[box]
            owner_l.append(box)
            centre_l.append(c)
            hu_l.append(u)
            hv_l.append(v)
    return (np.concatenate(owner_l), np.concatenate(centre_l), np.concatenate(hu_l),
            np.concatenate(hv_l))


@dataclass(frozen=True)
class _Cells:
    """Cells on the boxes' surfaces being refined, in world coordinates.

    Attributes
    ----------
    owner : (n,) int — the box of each cell
    centres : (n, 3) float
    hu, hv : (n, 3) float — the cell's two in-plane half-size vectors
    settled : (n,) bool — the cell descends from one no triangle crosses: it is split only to
        resolve the clearance, and asked nothing that could change the verdict
    """

    owner: np.ndarray
    centres: FloatArray
    hu: FloatArray
    hv: FloatArray
    settled: np.ndarray

    def __len__(self) -> int:
        return len(self.owner)

    def select(self, mask: np.ndarray) -> _Cells:
        return _Cells(owner=self.owner[mask], centres=self.centres[mask], hu=self.hu[mask],
                      hv=self.hv[mask], settled=self.settled[mask])

    def quarters(self, mask: np.ndarray, settled: np.ndarray) -> _Cells:
        """The four quarter cells of each cell ``mask`` selects, each passing on its parent's
        ``settled`` (one per selected cell)."""
        owner = np.repeat(self.owner[mask], 4)
        hu, hv = np.repeat(self.hu[mask] / 2, 4, axis=0), np.repeat(self.hv[mask] / 2, 4, axis=0)
        signs = np.tile([[1, 1], [1, -1], [-1, 1], [-1, -1]], (len(owner) // 4, 1))
        centres = (np.repeat(self.centres[mask], 4, axis=0) + signs[:, :1] * hu
                   + signs[:, 1:] * hv)
        return _Cells(owner=owner, centres=centres, hu=hu, hv=hv, settled=np.repeat(settled, 4))


def _first_cells(shrunk: FloatArray, centres: FloatArray, rotations: FloatArray,
                 free: np.ndarray) -> _Cells:
    """The first pass's cells (edge ``CELL_START``) on the boxes still ``free``, in world
    coordinates, none settled; boxes as in :func:`boxes_free`, ``shrunk`` their half extents."""
    owner, local_c, local_u, local_v = _face_cells(shrunk, CELL_START)
    keep = free[owner]
    owner, local_c, local_u, local_v = owner[keep], local_c[keep], local_u[keep], local_v[keep]
    rot = rotations[owner]
    pts = np.einsum("nkc,nc->nk", rot, local_c) + centres[owner]
    hu = np.einsum("nkc,nc->nk", rot, local_u)
    hv = np.einsum("nkc,nc->nk", rot, local_v)
    return _Cells(owner=owner, centres=pts, hu=hu, hv=hv,
                  settled=np.zeros(len(owner), dtype=bool))


def _cell_distances(obj: ObjectDistance, cells: _Cells, clearance_of: bool
                    ) -> tuple[FloatArray, FloatArray, np.ndarray, np.ndarray]:
    """Per cell (n,): its circumradius ``r``; its centre's distance ``d`` to the object, exact
    where ``close`` and the bounding box's lower bound elsewhere; ``in_box``, the centre within
    ``r`` of the bounding box; ``close``, the cells whose exact distance is needed (near the
    object, or within the clearance horizon when it is resolved)."""
    r = np.sqrt(np.sum(cells.hu * cells.hu, axis=1) + np.sum(cells.hv * cells.hv, axis=1))
    d = obj.box_distance(cells.centres)
    in_box = d < r
    close = (d < 2 * r) | ((d - r < CLEARANCE_HORIZON) & clearance_of)
    if close.any():
        d[close] = obj.rays.distance(cells.centres[close])
    return r, d, in_box, close


def _inside_solid(obj: ObjectDistance, cells: _Cells, ask: np.ndarray) -> np.ndarray:
    """The boxes (distinct indices) of the cells ``ask`` selects whose centres lie inside the
    solid (by ray parity)."""
    if not ask.any():
        return np.zeros(0, dtype=np.int64)
    inside = obj.rays.inside(cells.centres[ask])
    return np.unique(cells.owner[np.flatnonzero(ask)[inside]])


def _representatives_inside(obj: ObjectDistance, centres: FloatArray, rotations: FloatArray,
                            shrunk: FloatArray) -> np.ndarray:
    """(k,) bool: some component's representative vertex lies inside each shrunk box (a
    component of the surface that crosses no face of the box is inside it exactly when its
    representative is)."""
    local = np.matmul(obj.representatives[None, :, :] - centres[:, None, :], rotations)
    return np.asarray(np.any(np.all(np.abs(local) < shrunk[:, None, :], axis=2), axis=1))


#: A probe point must lie this far inside a shrunk box, in every axis, to count as inside it
#: (far above the rounding of the transform into the box's frame, ~1e-17 m at object scale).
PROBE_MARGIN = 1e-9
#: Most probe points an object keeps (every k-th of its vertices and face centroids): a body
#: deep inside a scan holds hundreds of them, and testing 24 000 per batch of boxes cost more
#: than the cells it saves.
PROBE_MAX = 2048
#: Entries (probe points × box axes) per block of the inside-a-box test.
PROBE_BLOCK = 2_000_000


def probes_inside(obj: ObjectDistance, centres: FloatArray, rotations: FloatArray,
                  shrunk: FloatArray) -> np.ndarray:
    """(k,) bool: some probe point of the object lies strictly inside each box (centres (k, 3),
    rotations (k, 3, 3), half extents (k, 3)): each such box certainly collides."""
    k = len(centres)
    hit = np.zeros(k, dtype=bool)
    if not k or not len(obj.probes):
        return hit
    axes = rotations.transpose(0, 2, 1).reshape(3 * k, 3)        # every box's axes, stacked
    offset = np.einsum("kc,kjc->kj", centres, rotations.transpose(0, 2, 1)).reshape(-1)
    limit = (shrunk - PROBE_MARGIN).reshape(-1)
    step = max(1, PROBE_BLOCK // max(1, 3 * k))
    for start in range(0, len(obj.probes), step):
        local = obj.probes[start:start + step] @ axes.T - offset  # (p, 3k): coordinates per box
        within = np.abs(local) < limit
        hit |= (within[:, 0::3] & within[:, 1::3] & within[:, 2::3]).any(axis=0)
        if hit.all():
            break
    return hit


def boxes_free(obj: ObjectDistance, centres: FloatArray, rotations: FloatArray,
               halves: FloatArray, tolerance: float, clearance_of: bool = True
               ) -> tuple[np.ndarray, FloatArray]:
    """Certified collision check of boxes against the object (module doc).

    Parameters
    ----------
    centres : (k, 3) float — box centres, world
    rotations : (k, 3, 3) float — box axes (columns), world
    halves : (k, 3) float — half extents
    tolerance : how far the object may reach into a box
    clearance_of : resolve the clearance (below); without, only the verdict is certified and
        the clearance is a looser lower bound (a search tests many candidates and reports few)

    Returns
    -------
    free : (k,) bool
    clearance : (k,) float — for a free box, the object's distance to it from below: to within
        ``CELL_MIN`` where the object comes within ``CLEARANCE_HORIZON`` of it (the cells that
        may hold the nearest approach are refined to that size), within a factor of two beyond;
        negative: the object reaches that far into the box, ``-tolerance`` at worst. NaN for a
        box that collides (the check stops at its first collision)
    """
    k = len(centres)
    shrunk = np.maximum(halves - tolerance, 1e-9)
    free = np.ones(k, dtype=bool)
    clearance = np.full(k, np.inf)
    nearest = np.full(k, np.inf)
    free &= ~_representatives_inside(obj, centres, rotations, shrunk)
    free &= ~probes_inside(obj, centres, rotations, shrunk)
    cells = _first_cells(shrunk, centres, rotations, free)
    while len(cells):
        cells = cells.select(free[cells.owner])
        if not len(cells):
            break
        r, d, in_box, close = _cell_distances(obj, cells, clearance_of)
        # a cell no triangle crosses lies wholly on one side of the surface: inside the solid
        # (by its centre), it is a collision
        ask = obj.watertight & in_box & (d >= r) & ~cells.settled
        free[_inside_solid(obj, cells, ask)] = False
        # the nearest approach so far per box (a cell centre's distance bounds it from above);
        # a cell whose lower bound d - r does not exceed it may hold the minimum: refine it
        np.minimum.at(nearest, cells.owner[close], d[close])
        touching = (d < r) & (r <= CELL_MIN) & ~cells.settled
        if touching.any():
            free[np.unique(cells.owner[touching])] = False
        # within the horizon, refine where the nearest approach may be; farther out a cell's
        # lower bound d - r is within a factor of two of its distance, enough
        split = ((d < r) | (close & (d - r < nearest[cells.owner] - CELL_MIN) & clearance_of)
                 ) & (r > CELL_MIN)
        leaf = ~split & (d >= r)  # settled: no triangle within it, its bound is final
        np.minimum.at(clearance, cells.owner[leaf], (d - r)[leaf])
        cells = cells.quarters(split, cells.settled[split] | (d[split] >= r[split]))
    # a rejected box stopped at its first collision: how far the object reaches in is not known
    return free, np.where(free, clearance - tolerance, np.nan)
