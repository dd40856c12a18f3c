"""Grasp candidates of one level of Algorithm 2, batched: the lines through a grasp centre, the
contact pairs on them (``getContacts``) and their feasibility tests, and the candidates
themselves, every pair at every pointing direction ``t`` (their contact areas, ``extractAreas``,
eq. 1-2, are :mod:`tipforge.candidate_areas`).

A level's grid is ``α × β`` lines times ``t`` pointings. Each line ``d(α, β)`` gives contact pairs
``(c1, c2)``: ``c1`` where the line leaves the material along ``+d`` (outward normal ``n1 ≈ +d``),
``c2`` where it enters it (``n2 ≈ -d``). The shared pointing of a candidate is
``cos t · e + sin t · f`` with ``e = ∂d/∂β`` and ``f = d × e``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from tipforge.checks import FloatArray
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
