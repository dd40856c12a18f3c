"""Contact areas (eq. 1-2) and the difference measure γ (eq. 3).

A contact area is the part of an object's point cloud that lies in the cuboid ``w × l × h``
centred at a contact ``c`` and aligned with its contact frame (``X^F`` width, ``Y^F`` length,
``Z^F`` depth, spanning ``[-h/2, h/2]``), expressed in that frame. γ compares two such sets by
the mean squared z-difference between each point of the smaller set and its nearest neighbour
(3-D Euclidean distance) in the larger one.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from tipforge.checks import (
    FloatArray,
    check_points,
    check_positive,
    check_vector,
    tip_side_problem,
)
from tipforge.defaults import (
    FACING_FILTER,
    MIN_AREA_POINTS,
    TIP_DEPTH,
    TIP_LENGTH,
    TIP_WIDTH,
)
from tipforge.errors import ContactAreaError, GeometryError
from tipforge.frames import contact_frame


@dataclass(frozen=True)
class TipShape:
    """The fingertip's box: ``width`` w along X^F, ``length`` l along Y^F, ``depth`` h along Z^F.

    Metres; defaults in :mod:`tipforge.defaults` (20 × 20 mm pad, 25 mm deep box).
    """

    width: float = TIP_WIDTH
    length: float = TIP_LENGTH
    depth: float = TIP_DEPTH

    def __post_init__(self) -> None:
        for name in ("width", "length", "depth"):
            v = check_positive(getattr(self, name), f"tip {name}")
            wrong = tip_side_problem(v)
            if wrong:
                raise GeometryError(f"Expected tip {name} {wrong}, got {v:g}")
            object.__setattr__(self, name, v)

    @property
    def half_extents(self) -> FloatArray:
        """(3,) float: ``(w/2, l/2, h/2)``."""
        return np.array([self.width, self.length, self.depth], dtype=np.float64) / 2.0

    def contains(self, local_points: ArrayLike) -> np.ndarray:
        """(n,) bool: which frame-coordinate points lie in the closed box."""
        q = check_points(local_points)
        return np.all(np.abs(q) <= self.half_extents, axis=1)


@dataclass(frozen=True)
class ContactArea:
    """A contact area ``C^F`` (eq. 2).

    Attributes
    ----------
    points : (n, 3) float
        The area's points in the contact frame.
    center : (3,) float
        The contact ``c`` in world coordinates.
    frame : (3, 3) float
        The contact frame, columns ``X^F, Y^F, Z^F``.
    indices : (n,) int
        Rows of the source point cloud that were kept.
    """

    points: FloatArray
    center: FloatArray
    frame: FloatArray
    indices: np.ndarray

    def __len__(self) -> int:
        return len(self.points)


def extract_area(
    points: ArrayLike,
    normals: ArrayLike,
    center: ArrayLike,
    normal: ArrayLike,
    pointing: ArrayLike,
    tip: TipShape,
    facing: bool = FACING_FILTER,
    min_points: int = MIN_AREA_POINTS,
) -> ContactArea:
    """Extract the contact area at a contact (eq. 1) and express it in its frame (eq. 2).

    Parameters
    ----------
    points, normals : (n, 3) float
        The object's point cloud and its unit outward normals.
    center : (3,) float
        The contact point ``c``.
    normal : (3,) float
        The direction out of the object that the pad faces against; ``Z^F = -normal``: an
        example contact's outward normal, or for a finger of a grasp the closing axis away
        from the other finger (:func:`tipforge.frames.finger_frames`).
    pointing : (3,) float
        The finger pointing direction ``t`` (not parallel to ``normal``).
    tip : TipShape
        The cuboid ``w × l × h``.
    facing : bool
        Keep only points whose normal faces the fingertip, ``n · Z^F < 0`` (DESIGN.md): the far
        side of a thin object inside the cuboid is not contact geometry.
    min_points : int
        Fewest points the area may hold (default ``MIN_AREA_POINTS`` = 32, twice the control
        points of the (3, 3) Bézier surface fitted to it); fewer raises ``ContactAreaError``.

    Returns
    -------
    ContactArea
    """
    p = check_points(points, "points")
    n = check_points(normals, "normals")
    if p.shape != n.shape:
        raise GeometryError(
            f"Expected points and normals of the same shape, got {p.shape} and {n.shape}"
        )
    c = check_vector(center, "center", nonzero=False)
    if not isinstance(tip, TipShape):
        raise GeometryError(f"Expected tip to be a TipShape, got {type(tip).__name__}")
    frame = contact_frame(normal, pointing)
    local = (p - c) @ frame
    keep = np.all(np.abs(local) <= tip.half_extents, axis=1)
    if facing:
        keep &= (n @ frame[:, 2]) < 0.0
    indices = np.flatnonzero(keep)
    if len(indices) < min_points:
        raise ContactAreaError(
            f"Contact area at {np.round(c, 6).tolist()} holds {len(indices)} points, fewer than "
            f"the minimum {min_points} (twice the control points of the fitted surface); "
            f"raise the sampling density or move the contact onto the object"
        )
    return ContactArea(points=local[indices], center=c, frame=frame, indices=indices)


def rms_mm(gamma: float, fingers: int = 1) -> float:
    """γ (m², eq. 3: a mean squared height error) as the RMS height error per finger in
    millimetres, ``√(γ / fingers) · 1000``: what a person reads. A plan's cost sums both
    fingers' γ, so its per-finger error takes ``fingers=2``."""
    return float(np.sqrt(gamma / fingers) * 1e3)


def _area_points(area: ContactArea | ArrayLike, name: str) -> FloatArray:
    pts = area.points if isinstance(area, ContactArea) else area
    return check_points(pts, name, allow_empty=False)


def _directed(source: FloatArray, tree: cKDTree, target_z: FloatArray) -> float:
    """Mean squared z-difference of ``source`` to its nearest neighbours in the tree."""
    _, idx = tree.query(source)
    return float(np.mean((source[:, 2] - target_z[idx]) ** 2))


def difference(a: ContactArea | ArrayLike, b: ContactArea | ArrayLike) -> float:
    """γ of eq. 3 between two contact areas in their contact frames (m²).

    The smaller set is the source; each source point is paired with its nearest neighbour in
    the other set by 3-D Euclidean distance, and γ is the mean squared z-difference. When both
    sets have the same size, either could be the source; γ is then the mean of both directions,
    which keeps it symmetric and independent of argument order (DESIGN.md: "break a tie in size
    deterministically").

    Parameters
    ----------
    a, b : (n, 3) float or ContactArea

    Returns
    -------
    float, ≥ 0
    """
    pa = _area_points(a, "contact area a")
    pb = _area_points(b, "contact area b")
    if len(pa) < len(pb):
        return _directed(pa, cKDTree(pb), pb[:, 2])
    if len(pb) < len(pa):
        return _directed(pb, cKDTree(pa), pa[:, 2])
    return 0.5 * (_directed(pa, cKDTree(pb), pb[:, 2]) + _directed(pb, cKDTree(pa), pa[:, 2]))


def difference_pairs(
    areas: Sequence[ContactArea | ArrayLike], pairs: ArrayLike
) -> FloatArray:
    """γ for the given (i, j) index pairs of ``areas``, one KD-tree per area.

    All sources that query one target area go through its tree in a single batched query, so the
    cost is one tree build per area and one query per target, not one of each per pair.

    Parameters
    ----------
    areas : sequence of N (n_i, 3) float or ContactArea
    pairs : (p, 2) int

    Returns
    -------
    gamma : (p,) float
    """
    pts = [_area_points(a, f"contact area {i}") for i, a in enumerate(areas)]
    pr = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if len(pr) and (pr.min() < 0 or pr.max() >= len(pts)):
        raise GeometryError(f"Expected pair indices in [0, {len(pts)}), got {pr.min()}..{pr.max()}")
    sizes = np.array([len(p) for p in pts], dtype=np.int64)
    i, j = pr[:, 0], pr[:, 1]
    # Directed jobs (source, target, pair row, weight): the smaller set is the source; a tie in
    # size contributes both directions with weight 1/2 each.
    si, sj = sizes[i], sizes[j]
    jobs_src = np.concatenate([i[si <= sj], j[sj <= si]])
    jobs_tgt = np.concatenate([j[si <= sj], i[sj <= si]])
    jobs_row = np.concatenate([np.flatnonzero(si <= sj), np.flatnonzero(sj <= si)])
    weight = np.where(si[jobs_row] == sj[jobs_row], 0.5, 1.0)
    gamma = np.zeros(len(pr), dtype=np.float64)
    same = jobs_src == jobs_tgt
    order = np.argsort(jobs_tgt, kind="stable")
    for target in np.unique(jobs_tgt[~same]):
        sel = order[(jobs_tgt[order] == target) & ~same[order]]
        sources = [pts[s] for s in jobs_src[sel]]
        stacked = np.concatenate(sources)
        # All cores for a big batch; below ~20 k points thread start-up costs more than it saves.
        _, idx = cKDTree(pts[target]).query(stacked, workers=query_workers(len(stacked)))
        sq = (stacked[:, 2] - pts[target][idx, 2]) ** 2
        starts = np.cumsum([0] + [len(s) for s in sources[:-1]])
        means = np.add.reduceat(sq, starts) / sizes[jobs_src[sel]]
        np.add.at(gamma, jobs_row[sel], weight[sel] * means)
    return gamma


def difference_matrix(areas: Sequence[ContactArea | ArrayLike]) -> FloatArray:
    """The (N, N) symmetric matrix of γ between all contact areas, zero on the diagonal.

    One KD-tree per area (see :func:`difference_pairs`); equal to calling :func:`difference`
    on every pair.
    """
    n = len(areas)
    out = np.zeros((n, n), dtype=np.float64)
    if n < 2:
        for k, a in enumerate(areas):
            _area_points(a, f"contact area {k}")
        return out
    iu, ju = np.triu_indices(n, k=1)
    g = difference_pairs(areas, np.stack([iu, ju], axis=1))
    out[iu, ju] = g
    out[ju, iu] = g
    return out


#: Below this many query points a KD-tree query runs on one thread: starting scipy's worker
#: threads costs more than they save. Measured on a 64 × 64 fingertip grid with query points
#: 2 mm off it (2 cores): 20 k points 21 ms on one thread, 28 ms on all; 50 k 55 ms against
#: 32 ms; the robustness loop's few hundred points per query lost 0.7 of 0.9 s to thread start.
PARALLEL_QUERY_POINTS = 40_000


def query_workers(points: int) -> int:
    """``workers`` for ``cKDTree.query`` of ``points`` points (see PARALLEL_QUERY_POINTS)."""
    return -1 if points >= PARALLEL_QUERY_POINTS else 1


class DifferenceTarget:
    """A fixed point set to compare many contact areas with, e.g. a fingertip's discretised
    surface: its KD-tree is built once.

    Attributes
    ----------
    points : (m, 3) float
    tree : scipy.spatial.cKDTree over ``points``
    level : float or None
        The common z of every target point when they all have the same one (a flat fingertip):
        then whichever point is nearest, its z is ``level``, so eq. 3's terms need no
        nearest-neighbour query and are bit-for-bit those of one.
    """

    def __init__(self, points: ArrayLike, leafsize: int = 16) -> None:
        from tipforge.heightgrid import HeightGrid, grid_shape

        self.points = check_points(points, "target points", allow_empty=False)
        self.tree = cKDTree(self.points, leafsize=leafsize)
        z = self.points[:, 2]
        self.level: float | None = float(z[0]) if np.all(z == z[0]) else None
        shape = grid_shape(self.points) if self.level is None else None
        #: a fingertip's discretisation is a regular x-y grid: its exact nearest points by
        #: blocks (tipforge.heightgrid), several times faster than the KD-tree
        self.grid = None if shape is None else HeightGrid(self.points, shape)

    def _nearest_z(self, stacked: FloatArray) -> FloatArray:
        """z of each point's nearest target point (eq. 3's correspondence)."""
        if self.level is not None:
            return np.full(len(stacked), self.level)
        if self.grid is not None:
            return self.grid.nearest_z(stacked)
        _, nn = self.tree.query(stacked, workers=query_workers(len(stacked)))
        return np.asarray(self.points[nn, 2])

    def gammas(self, areas: Sequence[FloatArray]) -> FloatArray:
        """γ(target, C) for each area, exactly as :func:`difference` computes it: one batched
        KD-tree query for every area that is the smaller set (the usual case, the area is then
        the source), :func:`difference` for any area as large as the target.

        Returns
        -------
        (len(areas),) float
        """
        out = np.empty(len(areas))
        sizes = np.array([len(a) for a in areas], dtype=np.int64)
        small = np.flatnonzero(sizes < len(self.points))
        if len(small):
            stacked = np.concatenate([areas[int(i)] for i in small])
            sq = (stacked[:, 2] - self._nearest_z(stacked)) ** 2
            bounds = np.concatenate([[0], np.cumsum(sizes[small])])
            # np.mean per area, as difference() does (same summation, same rounding)
            out[small] = [np.mean(sq[a:b]) for a, b in itertools.pairwise(bounds)]
        for i in np.flatnonzero(sizes >= len(self.points)):
            out[i] = difference(self.points, areas[int(i)])
        return out

    def partial_sums(self, areas: Sequence[FloatArray], stride: int,
                     offset: int = 0) -> FloatArray:
        """Σ of the squared z-differences over the points ``offset::stride`` of each area (one
        query for all): divided by the area's size, a lower bound of its γ while the area is
        the source, since every term of eq. 3's mean is ≥ 0.

        Returns
        -------
        (len(areas),) float
        """
        subsets = [a[offset::stride] for a in areas]
        sizes = np.array([len(a) for a in subsets], dtype=np.int64)
        stacked = np.concatenate(subsets)
        sq = (stacked[:, 2] - self._nearest_z(stacked)) ** 2
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        return np.asarray(np.add.reduceat(sq, starts))


#: Voxel edge of :class:`HeightTable`: 0.5 mm, a bit more than the 0.32 mm spacing of a 64 × 64
#: fingertip grid on a 20 mm pad. Measured on the planner's candidate areas of a YCB scan with a
#: designed pair (1616 candidates, 1.3 M points): γ within 0.3 % of eq. 3's (median), the exact
#: best among the screen's best four, a tenth of the exact queries' time.
SCREEN_VOXEL = 0.0005


class HeightTable:
    """A screening approximation of eq. 3's correspondence against a fixed target: the z of
    the target point nearest to the centre of the voxel that holds the query point.

    The table covers a box ``|x|, |y|, |z| ≤ half`` (the pad's box, where every contact area
    lies) in voxels of edge ``voxel``; a query is one index computation and one look-up instead
    of a KD-tree search. It is not eq. 3: where the nearest target point of a query differs from
    that of its voxel's centre, the z differs by about (slope × voxel). The planner uses it only
    to rank candidates, and re-scores the ones it keeps with :class:`DifferenceTarget`.

    Attributes
    ----------
    half : (3,) float
    voxel : float
    heights : (nx, ny, nz) float
    """

    def __init__(self, target: DifferenceTarget, half: ArrayLike, voxel: float = SCREEN_VOXEL
                 ) -> None:
        self.half = np.asarray(half, dtype=np.float64).reshape(3)
        self.voxel = check_positive(voxel, "screening voxel")
        dims = np.maximum(1, np.ceil(2 * self.half / self.voxel).astype(np.int64))
        axes = [-h + self.voxel * (np.arange(n) + 0.5) for h, n in zip(self.half, dims,
                                                                        strict=True)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.heights = target._nearest_z(centres).reshape(*dims)
        self._dims = dims

    def flat_index(self, x: FloatArray, y: FloatArray, z: FloatArray) -> np.ndarray:
        """(n,) int: the voxel of each frame point ``(x, y, z)`` ((n,) arrays) in
        :attr:`heights` raveled; points outside the box are clamped onto it."""
        nx, ny, nz = (int(d) for d in self._dims)
        inv = 1.0 / self.voxel
        out = np.clip(((x + self.half[0]) * inv).astype(np.int64), 0, nx - 1)
        out *= ny
        out += np.clip(((y + self.half[1]) * inv).astype(np.int64), 0, ny - 1)
        out *= nz
        out += np.clip(((z + self.half[2]) * inv).astype(np.int64), 0, nz - 1)
        return out

    def same_grid(self, other: HeightTable) -> bool:
        """Whether ``other`` has the same voxels (one :meth:`flat_index` serves both)."""
        return bool(self.voxel == other.voxel and np.array_equal(self.half, other.half))

    def nearest_z(self, points: FloatArray) -> FloatArray:
        """(n,) float: the screening z for (n, 3) frame points (clamped into the box)."""
        p = np.asarray(points, dtype=np.float64)
        return np.asarray(self.heights.reshape(-1)[self.flat_index(p[:, 0], p[:, 1], p[:, 2])])
