"""The contact areas (eq. 1-2, Algorithm 2's ``extractAreas``) of every candidate of a level
(:mod:`tipforge.candidates`): each contact pair for each pointing direction ``t``, at once.

The areas of all candidates are extracted at once and never materialised one by one: every
contact's neighbourhood is expressed once in a base frame of its pad's ``Z^F`` (the closing axis
of its grasp, :func:`tipforge.frames.finger_frames`), and the frames of the
``t`` sweep are rotations about ``Z^F`` of that base frame (``Y^F`` is the pointing made
orthogonal to ``Z^F``, so two frames of one contact differ by a turn about ``Z^F``). A point's
``z`` is then the same for every ``t``, and ``(x, y)`` turn by a 2 × 2 rotation. The areas are
the same point sets as :func:`tipforge.contact.extract_area` gives in the fingers' frames
(their coordinates agree to
rounding, ~1e-18 m), in the cloud's order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tipforge.candidates import ContactPairs
from tipforge.checks import FloatArray
from tipforge.contact import TipShape
from tipforge.defaults import PARALLEL_TOL
from tipforge.frames import closing_directions
from tipforge.sampling import PointCloud


def base_frames(normals: FloatArray) -> FloatArray:
    """(m, 3, 3) right-handed frames with ``Z = -normal``: the base of each contact's ``t``
    sweep (any completion of ``Z`` serves: the sweep's frames are turns of it about ``Z``).
    ``normals`` (m, 3): the directions ``Z^F`` opposes (a grasp's: its closing axis, each
    contact's pointing away from the other, :func:`tipforge.frames.closing_directions`)."""
    z = -normals / np.linalg.norm(normals, axis=1, keepdims=True)
    helper = np.where((np.abs(z[:, 0]) < 0.9)[:, None], [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    y = helper - np.sum(helper * z, axis=1)[:, None] * z
    y /= np.linalg.norm(y, axis=1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=2)


@dataclass(frozen=True)
class SweepFrames:
    """The contact frames of every (contact, t): ``Y^F = a X0 + b Y0`` in each contact's base
    frame ``(X0, Y0, Z)``, so a base-frame point ``(x0, y0, z)`` is at
    ``(b x0 - a y0, a x0 + b y0, z)`` in frame (contact, t).

    Attributes
    ----------
    base : (m, 3, 3) float — base frames, columns ``X0, Y0, Z``
    a, b : (m, T) float
    valid : (m, T) bool — False where the pointing is parallel to the normal (no frame)
    """

    base: FloatArray
    a: FloatArray
    b: FloatArray
    valid: np.ndarray

    def frame(self, j: int, q: int) -> FloatArray:
        """The (3, 3) contact frame of contact ``j`` at pointing ``q`` (columns X, Y, Z)."""
        x0, y0, z = self.base[j].T
        a, b = self.a[j, q], self.b[j, q]
        return np.stack([b * x0 - a * y0, a * x0 + b * y0, z], axis=1)


def sweep_frames(normals: FloatArray, pointings: FloatArray) -> SweepFrames:
    """Frames of ``m`` contacts for ``T`` pointings each: normals (m, 3) (the directions
    ``Z^F`` opposes, :func:`base_frames`), pointings (m, T, 3). ``Y^F`` is the pointing made
    orthogonal to ``Z^F = -n`` (:func:`tipforge.frames.contact_frame`); a pointing within
    ``PARALLEL_TOL`` of ``n`` has no frame (``valid`` False)."""
    base = base_frames(normals)
    z = base[:, :, 2]
    t = pointings
    y = t - np.einsum("mtk,mk->mt", t, z)[:, :, None] * z[:, None, :]
    y_len = np.linalg.norm(y, axis=2)
    valid = y_len > PARALLEL_TOL * np.linalg.norm(t, axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        y = y / y_len[:, :, None]
    a = np.einsum("mtk,mk->mt", y, base[:, :, 0])
    b = np.einsum("mtk,mk->mt", y, base[:, :, 1])
    return SweepFrames(base=base, a=np.where(valid, a, 0.0), b=np.where(valid, b, 1.0),
                       valid=valid)


#: A screening correspondence: frame coordinates x, y, z of n points (three (n,) arrays) to one
#: (n,) array of nearest-target heights per target.
NearestZ = Callable[[FloatArray, FloatArray, FloatArray], Sequence[FloatArray]]


@dataclass(frozen=True)
class CandidateAreas:
    """The contact areas of every candidate (pair, t) of a level.

    Contact ``2p`` is pair ``p``'s ``c1``, contact ``2p + 1`` its ``c2``. The neighbourhood of
    every contact is stored once, flattened and in cloud order per contact; ``inside[q]`` says
    which of its points lie in the pad's box in the frame of pointing ``q``.

    Attributes
    ----------
    frames : SweepFrames of the 2p contacts
    owner : (N,) int — the contact of each stored point (sorted)
    x0, y0, z : (N,) float — each point in its contact's base frame (z is the frame's z for
        every t)
    inside : (T, N) bool
    counts : (2p, T) int — points per area
    screen : per screening target, (2p, T) float: ``Σ (z - z_nn)²`` over every area, when the
        areas were extracted with a screening correspondence (else empty)
    """

    frames: SweepFrames
    owner: np.ndarray
    x0: FloatArray
    y0: FloatArray
    z: FloatArray
    inside: np.ndarray
    counts: np.ndarray
    screen: tuple[FloatArray, ...] = ()

    @property
    def contacts(self) -> int:
        return int(self.counts.shape[0])

    def rotated(self, q: int, rows: np.ndarray) -> FloatArray:
        """Stored points ``rows`` in the frames of pointing ``q``, (n, 3)."""
        own = self.owner[rows]
        a, b = self.frames.a[own, q], self.frames.b[own, q]
        x0, y0 = self.x0[rows], self.y0[rows]
        return np.column_stack([b * x0 - a * y0, a * x0 + b * y0, self.z[rows]])

    def area(self, contact: int, q: int) -> FloatArray:
        """The contact area (n, 3) of ``contact`` at pointing ``q``, in its frame, cloud order."""
        lo = int(np.searchsorted(self.owner, contact, side="left"))
        hi = int(np.searchsorted(self.owner, contact, side="right"))
        return self.rotated(q, lo + np.flatnonzero(self.inside[q, lo:hi]))


@dataclass(frozen=True)
class ScreenTables:
    """A screening correspondence as arrays the compiled sweep reads: per target its level
    (flat tips) or its voxel table of heights, on one voxel grid. Calling it screens points as
    :func:`tipforge.matching.screening_z` does."""

    levels: FloatArray
    flat: np.ndarray
    heights: FloatArray
    half: FloatArray
    voxel: float

    @property
    def tables(self) -> ScreenTables:
        return self

    def __call__(self, x: FloatArray, y: FloatArray, z: FloatArray) -> list[FloatArray]:
        _, nx, ny, nz = self.heights.shape
        inv = 1.0 / self.voxel
        ix = np.clip(((x + self.half[0]) * inv).astype(np.int64), 0, nx - 1)
        iy = np.clip(((y + self.half[1]) * inv).astype(np.int64), 0, ny - 1)
        iz = np.clip(((z + self.half[2]) * inv).astype(np.int64), 0, nz - 1)
        return [np.full(len(x), lv) if f else self.heights[k, ix, iy, iz]
                for k, (lv, f) in enumerate(zip(self.levels, self.flat, strict=True))]


def _swept(x0: FloatArray, y0: FloatArray, z: FloatArray, sizes: np.ndarray,
           frames: SweepFrames, half: FloatArray, tables: ScreenTables | None
           ) -> tuple[np.ndarray, np.ndarray, tuple[FloatArray, ...]]:
    """The compiled sweep (:mod:`tipforge.sweep_kernel`): inside, counts and the screening
    sums per target."""
    from tipforge.sweep_kernel import sweep

    if tables is None:
        levels, flat = np.zeros(0), np.zeros(0, dtype=bool)
        heights, thalf, voxel = np.zeros((0, 1, 1, 1)), np.ones(3), 1.0
    else:
        levels, flat, heights = tables.levels, tables.flat, tables.heights
        thalf, voxel = tables.half, tables.voxel
    inside, counts, sums = sweep(x0, y0, z, sizes, np.ascontiguousarray(frames.a),
                                 np.ascontiguousarray(frames.b),
                                 np.ascontiguousarray(frames.valid),
                                 np.asarray(half, dtype=np.float64), levels, flat, heights,
                                 np.asarray(thalf, dtype=np.float64), float(voxel))
    return inside, counts, tuple(sums[k] for k in range(len(levels)))


def _segment_sums(values: FloatArray, sizes: np.ndarray) -> FloatArray:
    """Sums of consecutive segments of ``values`` with the given sizes (zero for empty ones)."""
    out = np.zeros(len(sizes))
    full = sizes > 0
    if full.any():
        starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        out[full] = np.add.reduceat(values, starts[full])
    return out


def _interleaved(first: FloatArray, second: FloatArray) -> FloatArray:
    """(2p, 3) float: ``first[i]`` in row 2i and ``second[i]`` in row 2i + 1 (the contacts of
    p pairs, first (p, 3) and second (p, 3): contact 2i is pair i's ``c1``, 2i + 1 its ``c2``)."""
    out = np.empty((2 * len(first), 3))
    out[0::2], out[1::2] = first, second
    return out


def _neighbourhoods(cloud: PointCloud, tree: cKDTree, centres: FloatArray, frames: SweepFrames,
                    half: FloatArray, facing: bool) -> tuple[FloatArray, np.ndarray]:
    """The cloud's points that some turn of each contact's frame about ``Z^F`` can bring into
    the pad's box (``|z|`` within it, ``x² + y²`` within its half-diagonal; facing the pad too
    with ``facing``), in the contact's base frame and cloud order: all of them stacked (N, 3)
    float, and how many each contact has (m,) int. ``centres`` (m, 3) float."""
    m = len(centres)
    reach = float(np.linalg.norm(half))
    hoods = tree.query_ball_point(centres, reach, return_sorted=True, workers=-1) if m else []
    bases, sizes = [], np.zeros(m, dtype=np.int64)
    for j, hood in enumerate(hoods):  # one small matmul per contact beats one (N, 3, 3) einsum
        idx = np.asarray(hood, dtype=np.int64)
        local = (cloud.points[idx] - centres[j]) @ frames.base[j]
        keep = np.abs(local[:, 2]) <= half[2]
        keep &= local[:, 0] ** 2 + local[:, 1] ** 2 <= half[0] ** 2 + half[1] ** 2
        if facing:
            keep &= cloud.normals[idx] @ frames.base[j, :, 2] < 0.0
        bases.append(local[keep])
        sizes[j] = int(keep.sum())
    return (np.concatenate(bases) if bases else np.zeros((0, 3))), sizes


def _swept_numpy(x0: FloatArray, y0: FloatArray, z: FloatArray, sizes: np.ndarray,
                 frames: SweepFrames, half: FloatArray, count: int, screen: NearestZ | None,
                 targets: int) -> tuple[np.ndarray, np.ndarray, tuple[FloatArray, ...]]:
    """:func:`_swept` in numpy, its reference (equal to rounding): the ``count`` pointings one
    by one over every stored point (N,), ``sizes`` (m,) per contact."""
    m, n = len(sizes), len(x0)
    inside = np.zeros((count, n), dtype=bool)
    counts = np.zeros((m, count), dtype=np.int64)
    sums = tuple(np.zeros((m, count)) for _ in range(targets if screen is not None else 0))
    every = bool(frames.valid.all())
    x, y, tmp = np.empty(n), np.empty(n), np.empty(n)
    for q in range(count):
        a = np.repeat(frames.a[:, q], sizes)
        b = np.repeat(frames.b[:, q], sizes)
        np.multiply(b, x0, out=x)  # x = b x0 - a y0, y = a x0 + b y0, in place: the loop runs
        x -= np.multiply(a, y0, out=tmp)  # over every stored point
        np.multiply(a, x0, out=y)
        y += np.multiply(b, y0, out=tmp)
        ins = inside[q]
        np.less_equal(np.abs(x, out=tmp), half[0], out=ins)
        ins &= np.abs(y, out=tmp) <= half[1]
        if not every:
            ins &= np.repeat(frames.valid[:, q], sizes)
        per = _segment_sums(ins.astype(np.float64), sizes).astype(np.int64)
        counts[:, q] = per
        if sums:
            sel = np.flatnonzero(ins)
            zs = z[sel]
            for total, z_nn in zip(sums, screen(x[sel], y[sel], zs), strict=True):  # type: ignore[misc]
                total[:, q] = _segment_sums((zs - z_nn) ** 2, per)
    return inside, counts, sums


def extract_areas(cloud: PointCloud, tree: cKDTree, pairs: ContactPairs, pointings: FloatArray,
                  tip: TipShape, facing: bool = True, screen: NearestZ | None = None,
                  targets: int = 0, compiled: bool = True) -> CandidateAreas:
    """The contact areas (eq. 1-2) of every pair for every pointing, at once.

    Parameters
    ----------
    cloud, tree : the object's point cloud and its KD-tree
    pairs : the level's contact pairs
    pointings : (p, T, 3) float — the shared pointing of each (pair, t)
    tip : the pad's box
    facing : keep only points whose normal faces the pad (``n · Z^F < 0``), as
        :func:`tipforge.contact.extract_area` does by default
    screen, targets : a screening correspondence for ``targets`` targets; with it, the
        squared z-differences of every area are summed in the same pass (``screen``)
    compiled : sweep the pointings in :mod:`tipforge.sweep_kernel` (default) where ``screen``
        offers its tables (a :class:`ScreenTables`), else in the numpy loop
        (:func:`_swept_numpy`, the reference, equal to rounding)
    """
    # each pad faces along the closing axis (tipforge.frames.finger_frames), not the surface
    centres = _interleaved(pairs.c1, pairs.c2)
    frames = sweep_frames(closing_directions(pairs.c1, pairs.c2), np.repeat(pointings, 2, axis=0))
    half = tip.half_extents
    base, sizes = _neighbourhoods(cloud, tree, centres, frames, half, facing)
    owner = np.repeat(np.arange(len(sizes)), sizes)
    x0, y0, z = (np.ascontiguousarray(base[:, i]) for i in range(3))
    count = pointings.shape[1] if pointings.ndim == 3 else 0
    tables = None if screen is None else getattr(screen, "tables", None)
    if compiled and (screen is None or tables is not None):
        inside, counts, sums = _swept(x0, y0, z, sizes, frames, half, tables)
    else:
        inside, counts, sums = _swept_numpy(x0, y0, z, sizes, frames, half, count, screen,
                                            targets)
    return CandidateAreas(frames=frames, owner=owner, x0=x0, y0=y0, z=z, inside=inside,
                          counts=counts, screen=sums)
