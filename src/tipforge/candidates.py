"""Grasp candidates of one level of Algorithm 2, batched: the lines through a grasp centre, the
contact pairs on them (``getContacts``), and the contact areas of every pair for every pointing
direction ``t`` (``extractAreas``, eq. 1-2).

A level's grid is ``α × β`` lines times ``t`` pointings. Each line ``d(α, β)`` gives contact pairs
``(c1, c2)``: ``c1`` where the line leaves the material along ``+d`` (outward normal ``n1 ≈ +d``),
``c2`` where it enters it (``n2 ≈ -d``). The shared pointing of a candidate is
``cos t · e + sin t · f`` with ``e = ∂d/∂β`` and ``f = d × e``.

The areas of all candidates are extracted at once and never materialised one by one: every
contact's neighbourhood is expressed once in a base frame of its normal, and the frames of the
``t`` sweep are rotations about ``Z^F`` of that base frame (``Y^F`` is the pointing made
orthogonal to ``Z^F``, so two frames of one contact differ by a turn about ``Z^F``). A point's
``z`` is then the same for every ``t``, and ``(x, y)`` turn by a 2 × 2 rotation. The areas are
the same point sets as :func:`tipforge.contact.extract_area` gives (their coordinates agree to
rounding, ~1e-18 m), in the cloud's order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tipforge.checks import FloatArray
from tipforge.contact import TipShape
from tipforge.defaults import PARALLEL_TOL
from tipforge.rays import RayScene
from tipforge.sampling import PointCloud

#: A row of the (α, β) grid whose |cos β| is below this is the pole: every α gives the same line
#: (the search frame's z-axis), so the row is cast once. 1e-12 is far above the rounding of
#: cos(±π/2) (6e-17) and far below any grid step's cosine.
POLE_TOL = 1e-12


@dataclass(frozen=True)
class Lines:
    """Lines of a level through one grasp centre, in (α, β) order.

    Attributes
    ----------
    alpha, beta : (n,) float — the spherical angles of each line
    d : (n, 3) float — unit directions ``d(α, β)`` in world coordinates
    e, f : (n, 3) float — ``∂d/∂β`` and ``d × e``: the pointing ``t = 0`` and ``t = π/2``
    """

    alpha: FloatArray
    beta: FloatArray
    d: FloatArray
    e: FloatArray
    f: FloatArray

    def __len__(self) -> int:
        return len(self.alpha)


def directions(frame: FloatArray, alpha: FloatArray, beta: FloatArray
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Unit ``d(α, β) = (cos β cos α, cos β sin α, sin β)`` in the search frame, its ``∂/∂β``
    direction ``e`` and ``f = d × e``, all in world coordinates, (n, 3) each."""
    ca, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    d = np.stack([cb * ca, cb * sa, sb], axis=-1) @ frame.T
    e = np.stack([-sb * ca, -sb * sa, cb], axis=-1) @ frame.T
    return d, e, np.cross(d, e)


def level_lines(frame: FloatArray, alphas: FloatArray, betas: FloatArray) -> Lines:
    """The ``α × β`` lines of a level (α-major, as Algorithm 2 loops), with each pole row cast
    once (its first α): at ``cos β = 0`` every α is the same line."""
    grid_a, grid_b = np.meshgrid(alphas, betas, indexing="ij")
    aa, bb = grid_a.reshape(-1), grid_b.reshape(-1)
    pole = np.abs(np.cos(bb)) <= POLE_TOL
    first = np.zeros(len(aa), dtype=bool)
    for b in np.unique(bb[pole]):
        first[np.flatnonzero(pole & (bb == b))[0]] = True
    keep = ~pole | first
    aa, bb = aa[keep], bb[keep]
    d, e, f = directions(frame, aa, bb)
    return Lines(alpha=aa, beta=bb, d=d, e=e, f=f)


def pointing_grid(t_star: float, half_range: float, count: int) -> FloatArray:
    """The ``t`` samples of a level: ``count`` values over ``t* ± half_range``.

    A range that spans the whole circle (level 1: ``±π``) is sampled as a half-open periodic
    grid centred on ``t*`` (``t* + 2π (k - ⌊count/2⌋) / count``), so no pointing is sampled
    twice (a closed grid over ``±π`` samples ``t* - π`` and ``t* + π``, the same pointing);
    narrower ranges keep the closed grid of Algorithm 2's ``linspace``.
    """
    if half_range >= np.pi:
        k = np.arange(count) - count // 2
        return t_star + 2.0 * np.pi * k / count
    return np.linspace(t_star - half_range, t_star + half_range, count)


@dataclass(frozen=True)
class ContactPairs:
    """Contact pairs on a level's lines: ``c1`` along ``+d`` (outward normal ``n1``), ``c2``
    along ``-d`` (``n2``), in line order (and along each line from the outermost pair).

    Attributes
    ----------
    line : (p,) int — the line of each pair (index into :class:`Lines`)
    c1, c2, n1, n2 : (p, 3) float
    """

    line: np.ndarray
    c1: FloatArray
    c2: FloatArray
    n1: FloatArray
    n2: FloatArray

    def __len__(self) -> int:
        return len(self.line)

    def select(self, mask: np.ndarray) -> ContactPairs:
        return ContactPairs(line=self.line[mask], c1=self.c1[mask], c2=self.c2[mask],
                            n1=self.n1[mask], n2=self.n2[mask])

    @property
    def width(self) -> FloatArray:
        """(p,) float: the opening ``|c1 - c2|``."""
        return np.asarray(np.linalg.norm(self.c1 - self.c2, axis=1))


def empty_pairs() -> ContactPairs:
    z = np.zeros((0, 3))
    return ContactPairs(line=np.zeros(0, dtype=np.int64), c1=z, c2=z, n1=z, n2=z)


def contact_normals(tree: cKDTree, cloud: PointCloud, points: FloatArray,
                    face_normals: FloatArray, radius: float, consistent: bool = True
                    ) -> FloatArray:
    """Contact normals: the mean of the sampled normals within ``radius`` of each hit, oriented
    to the hit's outward face normal; the face normal where no sample is near. On an edge the
    face normal is one face's, on a scan it is noisy; the pad sees the surface around the
    contact. With ``consistent`` (a mesh whose faces are wound consistently, so its sampled
    normals all point outwards or all inwards) the samples are averaged as they are, and the
    mean is flipped if it points inwards; otherwise each sample's normal is first oriented to
    the face normal's side, which averages a scan with mixed winding correctly but folds the two
    sides of an edge sharper than 90° onto each other."""
    out = face_normals.copy()
    if radius <= 0 or len(points) == 0:
        return out
    normals = cloud.normals
    for k, idx in enumerate(tree.query_ball_point(points, radius)):
        if len(idx):
            m = normals[idx]
            if not consistent:
                m = np.where((m @ face_normals[k])[:, None] < 0, -m, m)
            s = m.sum(axis=0)
            norm = np.linalg.norm(s)
            if norm > 0:
                s = s / norm
                out[k] = -s if s @ face_normals[k] < 0 else s
    return out


def outermost_pairs(rays: RayScene, tree: cKDTree, cloud: PointCloud, centre: FloatArray,
                    lines: Lines, normal_radius: float, consistent: bool = True
                    ) -> ContactPairs:
    """Algorithm 2's ``getContacts``: the two outermost intersections of every line that hits
    the object at both ends, with their contact normals (:func:`contact_normals`)."""
    hits = rays.outermost(np.repeat(centre[None, :], len(lines), axis=0), lines.d)
    k = np.flatnonzero(hits.hit)
    return ContactPairs(
        line=k, c1=hits.c1[k], c2=hits.c2[k],
        n1=contact_normals(tree, cloud, hits.c1[k], hits.n1[k], normal_radius, consistent),
        n2=contact_normals(tree, cloud, hits.c2[k], hits.n2[k], normal_radius, consistent))


def solid_pairs(rays: RayScene, tree: cKDTree, cloud: PointCloud, centre: FloatArray,
                lines: Lines, normal_radius: float, consistent: bool = True) -> ContactPairs:
    """Every pair of crossings of each line that bounds solid material the fingers can close
    on: a crossing where the line enters the solid (``c2``, going along ``+d``) and a later one
    where it leaves it (``c1``), so a bowl's wall, each tube of a ring and the whole ring are
    all candidates. Pairs are in line order, and along a line from the outermost pair inwards
    (by decreasing opening, then by position). A line whose crossings have no parity (an odd
    count: a hole of a non-watertight mesh or a tangent hit) contributes its outermost pair
    only, with the normals oriented as :meth:`tipforge.rays.RayScene.outermost` does."""
    if len(lines) == 0:
        return empty_pairs()
    x = rays.crossings(np.repeat(centre[None, :], len(lines), axis=0), lines.d)
    start = np.concatenate([[0], np.cumsum(x.count)[:-1]])
    line_l, i1_l, i2_l = [], [], []
    for k in np.flatnonzero(x.count >= 2):
        lo, n = int(start[k]), int(x.count[k])
        if x.closed[k]:
            enter = lo + np.arange(0, n, 2)
            leave = lo + np.arange(1, n, 2)
            e, lv = np.meshgrid(enter, leave, indexing="ij")
            ok = e < lv
            e, lv = e[ok], lv[ok]
            order = np.lexsort((x.s[e], -(x.s[lv] - x.s[e])))
            i2_l.append(e[order])
            i1_l.append(lv[order])
        else:
            i2_l.append(np.array([lo]))
            i1_l.append(np.array([lo + n - 1]))
        line_l.append(np.full(len(i1_l[-1]), k))
    if not line_l:
        return empty_pairs()
    line, i1, i2 = np.concatenate(line_l), np.concatenate(i1_l), np.concatenate(i2_l)
    n1, n2 = x.normals[i1].copy(), x.normals[i2].copy()
    odd = ~x.closed[line]
    d = lines.d[line]
    # without parity, orient the outermost crossings outwards as a ray from outside sees them
    n1[odd] = np.where((np.sum(n1[odd] * d[odd], axis=1) < 0)[:, None], -n1[odd], n1[odd])
    n2[odd] = np.where((np.sum(n2[odd] * d[odd], axis=1) > 0)[:, None], -n2[odd], n2[odd])
    c1, c2 = x.points[i1], x.points[i2]
    return ContactPairs(line=line, c1=c1, c2=c2,
                        n1=contact_normals(tree, cloud, c1, n1, normal_radius, consistent),
                        n2=contact_normals(tree, cloud, c2, n2, normal_radius, consistent))


def eq11(pairs: ContactPairs, omega1: float, omega2: float, epsilon: float) -> np.ndarray:
    """(p,) bool: eq. 11, the opening ``Ω1 ≤ |c1 - c2| ≤ Ω2`` and ``|n1 + n2| ≤ ε``."""
    width = pairs.width
    anti = np.linalg.norm(pairs.n1 + pairs.n2, axis=1)
    return (width >= omega1) & (width <= omega2) & (anti <= epsilon)


def friction_cone(pairs: ContactPairs, mu: float) -> np.ndarray:
    """(p,) bool: the grasp axis lies inside both contacts' friction cones of coefficient μ:
    the angle between the axis ``c1 - c2`` and each contact's inward normal is at most
    ``atan μ`` (a parallel gripper squeezes along the axis)."""
    axis = pairs.c1 - pairs.c2
    length = np.linalg.norm(axis, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = axis / length[:, None]
    cos_limit = 1.0 / np.sqrt(1.0 + mu * mu)
    # finger 1 pushes along -u into the object at c1 (inward normal -n1), finger 2 along +u
    return (length > 0) & (np.sum(u * pairs.n1, axis=1) >= cos_limit) & (
        np.sum(-u * pairs.n2, axis=1) >= cos_limit)


def axis_distance(pairs: ContactPairs, point: FloatArray) -> FloatArray:
    """(p,) float: distance from ``point`` (e.g. the centre of mass) to each grasp axis, the
    line through ``c1`` and ``c2``."""
    axis = pairs.c1 - pairs.c2
    length = np.linalg.norm(axis, axis=1)
    rel = point[None, :] - pairs.c2
    cross = np.linalg.norm(np.cross(rel, axis), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(length > 0, cross / length, np.linalg.norm(rel, axis=1))


@dataclass(frozen=True)
class Level:
    """The candidates of one level: contact pairs that passed the feasibility tests, times the
    pointings ``ts``; candidate ``k = p·T + q`` is pair p at pointing q (Algorithm 2's
    (α, β, t) order)."""

    lines: Lines
    pairs: ContactPairs
    ts: FloatArray
    pointing: FloatArray  # (p, T, 3)
    centre: FloatArray

    @property
    def size(self) -> int:
        return len(self.pairs) * len(self.ts)


def level_candidates(lines: Lines, pairs: ContactPairs, ts: FloatArray, centre: FloatArray
                     ) -> Level:
    """The candidates of a level from its feasible pairs and pointings."""
    e, f = lines.e[pairs.line], lines.f[pairs.line]
    pointing = (np.cos(ts)[None, :, None] * e[:, None, :]
                + np.sin(ts)[None, :, None] * f[:, None, :])
    return Level(lines=lines, pairs=pairs, ts=ts, pointing=pointing, centre=centre)


def base_frames(normals: FloatArray) -> FloatArray:
    """(m, 3, 3) right-handed frames with ``Z = -normal``: the base of each contact's ``t``
    sweep (any completion of ``Z`` serves: the sweep's frames are turns of it about ``Z``)."""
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
    """Frames of ``m`` contacts for ``T`` pointings each: normals (m, 3), pointings (m, T, 3).
    ``Y^F`` is the pointing made orthogonal to ``Z^F = -n`` (:func:`tipforge.frames.contact_frame`);
    a pointing within ``PARALLEL_TOL`` of the normal has no frame (``valid`` False)."""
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
        offers its tables (a :class:`ScreenTables`), else in the numpy loop below (the
        reference, equal to rounding)
    """
    m = 2 * len(pairs)
    normals = np.empty((m, 3))
    normals[0::2], normals[1::2] = pairs.n1, pairs.n2
    centres = np.empty((m, 3))
    centres[0::2], centres[1::2] = pairs.c1, pairs.c2
    frames = sweep_frames(normals, np.repeat(pointings, 2, axis=0))
    half = tip.half_extents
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
    base = np.concatenate(bases) if bases else np.zeros((0, 3))
    owner = np.repeat(np.arange(m), sizes)
    x0, y0, z = (np.ascontiguousarray(base[:, i]) for i in range(3))
    count = pointings.shape[1] if pointings.ndim == 3 else 0
    tables = None if screen is None else getattr(screen, "tables", None)
    if compiled and (screen is None or tables is not None):
        inside, counts, sums = _swept(x0, y0, z, sizes, frames, half, tables)
        return CandidateAreas(frames=frames, owner=owner, x0=x0, y0=y0, z=z, inside=inside,
                              counts=counts, screen=sums)
    n = len(owner)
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
    return CandidateAreas(frames=frames, owner=owner, x0=x0, y0=y0, z=z, inside=inside,
                          counts=counts, screen=sums)
