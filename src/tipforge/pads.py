"""Soft fingertip pads against a rigid object: the contact law of the pull-test model.

A pad is the designed Bézier surface on a soft layer of thickness ``s`` over a rigid core,
discretised into ``n × n`` elements of projected area ``A = w·l / n²`` (its Winkler columns run
along the pad's ``Z^F``, the closing axis its finger moves along,
:func:`tipforge.frames.finger_frames`). Around its contact the object's sampled surface is
expressed in the pad's frame and rasterised into a height field ``h(x, y)`` with its slopes
(each cell takes the tangent plane of the nearest sampled point that faces the pad, within
``raster_reach``; cells farther from every point are off the object).

The object is rigid and may move: a rotation ``R`` about its centre of mass ``m`` and a
translation ``d`` (world). For each element, the column through it meets the moved surface at
a point ``q`` (two Newton steps on the raster; exact after the first for a translation); the
element is pressed ``δ`` (the distance along the column from ``q`` back to the pad's surface,
where positive) and carries ``p = (E / s) δ`` (``CORE_STIFFNESS_FACTOR`` times stiffer past the
layer, where the core is reached).

The pressure law of a soft pad conforming to a rigid object, derived: the layer stores
``U = ½ Σ (E/s) δ² A``; moving the object by ``dt`` moves the column's meeting point by
``-(n·dt) / (n·ẑ)`` along the column (``n`` the object's unit normal there, into the object),
so the force on the object ``-∂U/∂t`` is ``(p A / (n·ẑ)) n``: along the object's normal, not
the pad's. A soft pad takes the rigid object's shape; its pressure acts across the interface,
which is the object's surface. (The earlier model pressed along the pad's own normal, which
credits a curved pad on a flat face with lateral forces no such contact has.) Its component
along the column is ``p A`` exactly, so the gripper's force balance stays linear in its opening.

Friction: an elastic stick of shear stiffness ``G / s = E / (3 s)`` (an incompressible layer) on
the tangential displacement between the element's meeting point and the object's material point
that met it when the pads closed, capped by Coulomb's ``μ N`` (slip), ``N`` the element's normal
force. Path-independent: the cap holds the peak of a monotone pull; what slipped is not
remembered.

The gripper is force-controlled and symmetric: both fingers retract by the same ``r`` along the
closing axis (each along its own ``Z^F``, the two opposite) until the mean of their axial loads
is the grip force; moving a pad along its own columns changes every ``δ`` by ``-r`` and nothing
else, so ``r`` is the root of a piecewise-linear equation, found exactly (plus one correction
for friction's axial part).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import cKDTree

from tipforge import bezier
from tipforge.checks import FloatArray
from tipforge.errors import TipforgeError
from tipforge.fingertip import Design
from tipforge.sampling import PointCloud

#: Stiffness factor beyond full compression of the layer (the rigid core).
CORE_STIFFNESS_FACTOR = 100.0
#: Steepest object slope the raster keeps (5: 79° from the pad's plane); a sample on a side wall
#: seen edge-on has no height field slope.
SLOPE_MAX = 5.0
#: Least cosine between an element's column and the object's normal in the force law (80°):
#: the 1 / (n·ẑ) of a contact seen nearly edge-on is capped there.
COS_MIN = float(np.cos(np.radians(80.0)))
#: How far beyond the raster's deepest height (along ``Z^F``, away from the pad) the corners
#: off the object fall (5 mm, more than any pad's advance): an element over a hole or past an
#: edge is out of contact.
EDGE_FALL = 0.005
#: Least slope of a column's meeting equation in its Newton steps (a guard, reached only by an
#: object turned far past the model's reach against its steepest slopes).
MEET_SLOPE_MIN = 0.05


_UP = np.array([0.0, 0.0, 1.0])


class PadError(TipforgeError):
    """A pad that cannot be set up (the object is not under it)."""


@lru_cache(maxsize=16)
def pad_elements(control: bytes, shape: tuple[int, ...], n: int) -> FloatArray:
    """(n², 3) element centres of a pad's Bézier surface, in its contact frame (a function of
    the design only: the robustness loop computes it once per fingertip)."""
    c = np.frombuffer(control, dtype=np.float64).reshape(shape)
    u = (np.arange(n) + 0.5) / n
    grid_u, grid_v = np.meshgrid(u, u, indexing="ij")
    xyz = bezier.evaluate(c, grid_u.reshape(-1), grid_v.reshape(-1))
    xyz.setflags(write=False)
    return xyz


@dataclass(frozen=True)
class Raster:
    """The object's height field under a pad: heights and slopes on a grid of cell ``h``
    from corner ``origin`` (NaN off the object), and the facing samples it was made from."""

    origin: FloatArray
    h: float
    height: FloatArray
    slope_x: FloatArray
    slope_y: FloatArray
    #: the facing samples it was made from, in the pad's frame (m, 3)
    points: FloatArray

    def table(self) -> FloatArray:
        """(cells, 3, 4) per cell (i, j) the bilinear coefficients (a, b, c, d) of height and
        slopes, ``a + b fx + c fy + d fx fy``: NaN where every corner is off the object; where
        only some are, those corners fall ``EDGE_FALL`` beyond the raster's deepest height
        (away from the pad: heights grow along ``Z^F``, into the object) with no slope, so an
        element crossing the object's edge (a rim, a hole, a face's border) loses its contact
        over one cell, not at once (a force that jumps has no equilibrium)."""
        f = np.stack([self.height, self.slope_x, self.slope_y], axis=-1)      # (nx, ny, 3)
        off = ~np.isfinite(self.height)
        floor = (float(np.nanmax(self.height)) if (~off).any() else 0.0) + EDGE_FALL
        filled = f.copy()
        filled[off] = (floor, 0.0, 0.0)
        f00, f10 = filled[:-1, :-1], filled[1:, :-1]
        f01, f11 = filled[:-1, 1:], filled[1:, 1:]
        coef = np.stack([f00, f10 - f00, f01 - f00, f11 - f10 - f01 + f00], axis=-1)
        gone = off[:-1, :-1] & off[1:, :-1] & off[:-1, 1:] & off[1:, 1:]
        coef[gone] = np.nan
        return coef.reshape(-1, 3, 4)

    def sample(self, xy: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Bilinear height and slopes at (..., 2) points (NaN off the raster), from
        :meth:`table`."""
        g = (xy - self.origin) / self.h
        g = np.where(np.isfinite(g), g, -1.0)  # undefined points are off the raster
        i0, j0 = np.floor(g[..., 0]).astype(np.int64), np.floor(g[..., 1]).astype(np.int64)
        fx, fy = g[..., 0] - i0, g[..., 1] - j0
        nx, ny = self.height.shape
        ok = (i0 >= 0) & (j0 >= 0) & (i0 < nx - 1) & (j0 < ny - 1)
        cell = np.clip(i0, 0, nx - 2) * (ny - 1) + np.clip(j0, 0, ny - 2)
        c = self.table()[cell]
        v = c[..., 0] + c[..., 1] * fx[..., None] + c[..., 2] * fy[..., None] + c[..., 3] * (
            fx * fy)[..., None]
        v = np.where(ok[..., None], v, np.nan)
        return v[..., 0], v[..., 1], v[..., 2]


def object_raster(cloud: PointCloud, frame: FloatArray, centre: FloatArray,
                  half: tuple[float, float], depth: float, cell: float, reach: float) -> Raster:
    """The object's surface facing a pad (frame (3, 3), centre (3,)) as a height field over
    ``|x| ≤ half[0]``, ``|y| ≤ half[1]``: each cell the tangent plane of the nearest facing
    sample within ``reach`` (a first-order reconstruction: smooth where the surface is, where
    the nearest sample alone would be a staircase)."""
    local = (cloud.points - centre) @ frame
    normals = cloud.normals @ frame
    near = ((normals[:, 2] < 0) & (np.abs(local[:, 0]) <= half[0] + reach)
            & (np.abs(local[:, 1]) <= half[1] + reach) & (np.abs(local[:, 2]) <= depth))
    pts, nrm = local[near], normals[near]
    origin = np.array([-half[0], -half[1]])
    nx, ny = int(np.ceil(2 * half[0] / cell)) + 1, int(np.ceil(2 * half[1] / cell)) + 1
    gx, gy = np.meshgrid(origin[0] + cell * np.arange(nx), origin[1] + cell * np.arange(ny),
                         indexing="ij")
    shape = gx.shape
    if not len(pts):
        empty = np.full(shape, np.nan)
        return Raster(origin=origin, h=cell, height=empty, slope_x=empty, slope_y=empty,
                      points=pts)
    grid = np.column_stack([gx.reshape(-1), gy.reshape(-1)])
    dist, idx = cKDTree(pts[:, :2]).query(grid)
    nz = np.minimum(nrm[idx, 2], -1e-12)
    sx = np.clip(-nrm[idx, 0] / nz, -SLOPE_MAX, SLOPE_MAX)
    sy = np.clip(-nrm[idx, 1] / nz, -SLOPE_MAX, SLOPE_MAX)
    z = pts[idx, 2] + sx * (grid[:, 0] - pts[idx, 0]) + sy * (grid[:, 1] - pts[idx, 1])
    off = dist > reach
    for a in (z, sx, sy):
        a[off] = np.nan
    return Raster(origin=origin, h=cell, height=z.reshape(shape), slope_x=sx.reshape(shape),
                  slope_y=sy.reshape(shape), points=pts)


@dataclass(frozen=True)
class Meeting:
    """Where each element's column meets the moved object, for a batch of poses (B, E).

    ``delta`` is the penetration at the pad's closing advance with the gripper not retracted
    (negative: a gap; NaN: off the object); ``point`` the meeting point and ``normal`` the
    object's unit normal there (into the object), both in the pad's frame; ``cos`` their
    ``n·ẑ`` (capped at ``COS_MIN``); ``slip`` the tangential displacement (pad frame) of the
    object's material point that met the element when the pads closed."""

    delta: FloatArray
    point: FloatArray
    normal: FloatArray
    cos: FloatArray
    slip: FloatArray


class Pad:
    """One fingertip at its contact: elements, the object's raster, its stiffnesses, and where
    it closed (``advance``) with the anchors of its friction."""

    def __init__(self, design: Design, frame: FloatArray, centre: FloatArray, raster: Raster,
                 modulus: float, thickness: float, elements: int) -> None:
        self.xyz = pad_elements(design.control.tobytes(), design.control.shape, int(elements))
        self.area = design.tip.width * design.tip.length / int(elements) ** 2
        self.frame, self.centre, self.raster = frame, centre, raster
        self.k = modulus / thickness
        self.kt = self.k / 3.0
        self.s = thickness
        self.advance = 0.0
        self.anchors = np.zeros_like(self.xyz)

    def meet(self, rotation: FloatArray, shift: FloatArray, com: FloatArray) -> Meeting:
        """The columns' meeting points with the object turned by ``rotation`` (B, 3, 3) about
        ``com`` (3,) and shifted by ``shift`` (B, 3), world; the pad at its ``advance``."""
        f = self.frame
        q_rot = np.matmul(f.T[None], np.matmul(rotation, f[None]))       # F^T R F
        t = np.einsum("bij,j->bi", rotation - np.eye(3), self.centre - com) + shift
        t = t @ f                                                          # F^T (...)
        tip = self.xyz + np.array([0.0, 0.0, self.advance])
        u0 = np.matmul(tip[None] - t[:, None, :], q_rot)                   # Q^T (ê - t)
        w = q_rot[:, 2, :][:, None, :]                                     # Q^T ẑ
        lam = np.zeros(u0.shape[:2])
        for _ in range(2):  # Newton on u_z(λ) = h(u_xy(λ)) along the column
            u = u0 + lam[..., None] * w
            hz, hx, hy = self.raster.sample(u[..., :2])
            g = u[..., 2] - hz
            dg = np.maximum(w[..., 2] - hx * w[..., 0] - hy * w[..., 1], MEET_SLOPE_MIN)
            lam = lam - g / dg
        u = u0 + lam[..., None] * w
        _, hx, hy = self.raster.sample(u[..., :2])
        nu = np.stack([-hx, -hy, np.ones_like(hx)], axis=-1)
        nu /= np.linalg.norm(nu, axis=-1, keepdims=True)
        normal = np.matmul(nu, q_rot.transpose(0, 2, 1))                   # Q ν
        point = tip[None] + lam[..., None] * _UP
        anchor = np.matmul(self.anchors[None], q_rot.transpose(0, 2, 1)) + t[:, None, :]
        slip = anchor - point
        slip -= np.sum(slip * normal, axis=-1, keepdims=True) * normal
        return _meeting(lam, point, normal, slip, tip[None])

    def pressure(self, delta: FloatArray) -> FloatArray:
        """Normal pressure (Pa) of elements pressed ``delta`` (m; ≤ 0 or NaN: none)."""
        return _pressure(delta, self.k, self.s)

    def forces(self, m: Meeting, retract: FloatArray, mu: float | FloatArray
               ) -> tuple[FloatArray, FloatArray]:
        """Per element, the force on the object (B, E, 3, pad frame) with the pad retracted by
        ``retract`` (B,), and its normal part's magnitude (B, E)."""
        p = self.pressure(m.delta - retract[:, None]) * self.area
        normal_force = p / m.cos
        stick = -self.kt * self.area * m.slip
        mag = np.linalg.norm(stick, axis=-1)
        cap = np.asarray(mu)[..., None] * normal_force if np.ndim(mu) else mu * normal_force
        scale = np.where(mag > cap, cap / np.maximum(mag, 1e-300), 1.0) * (p > 0)
        return normal_force[..., None] * m.normal + scale[..., None] * stick, normal_force

    def close(self, force: float) -> None:
        """Advance the pad along its columns until its axial load is ``force`` (the object at
        rest where it was planned), and anchor its friction there."""
        self.advance = 0.0
        rest = self.meet(np.eye(3)[None], np.zeros((1, 3)), self.centre)
        weight = np.where(np.isfinite(rest.delta), self.k * self.area, 0.0)
        if not np.any(weight > 0):
            raise PadError("the pad cannot reach the grip force: the object is not under it")
        # the advance a at which Σ w (δ + a)⁺ (+ the core past s) = force: retract by -a
        a = -opening([(rest.delta, weight, self.s)], force)[0]
        self.advance = float(a)
        # the object's surface points on the columns (the same whatever the advance)
        d0 = rest.delta[0]
        self.anchors = np.where(np.isfinite(d0)[:, None], self.xyz - _UP * d0[:, None], self.xyz)


def opening(pads: list[tuple[FloatArray, FloatArray, float]], force: float | FloatArray
            ) -> FloatArray:
    """The common retraction r (B,) at which the pads' mean axial pressure load is ``force``:
    each element (penetration δ (B, E), weight w = k A, layer s) pushes ``w (δ - r)`` while in
    contact, plus the core's extra ``(CORE - 1) w (δ - s - r)`` past the layer, so the mean load
    is a piecewise-linear, decreasing function of r with a breakpoint per element and layer;
    sorting the breakpoints gives the root without iterating. Where no contact can reach the
    force, r is the most negative breakpoint minus what the stiffest slope needs."""
    knots, weights = [], []
    for delta, w, s in pads:
        ok = np.isfinite(delta)
        ww = np.broadcast_to(w, delta.shape) / len(pads)
        knots += [np.where(ok, delta, -np.inf), np.where(ok, delta - s, -np.inf)]
        weights += [np.where(ok, ww, 0.0), np.where(ok, (CORE_STIFFNESS_FACTOR - 1) * ww, 0.0)]
    t_all = np.concatenate(knots, axis=-1)
    w_all = np.concatenate(weights, axis=-1)
    order = np.argsort(-t_all, axis=-1)
    t_sorted = np.take_along_axis(t_all, order, axis=-1)
    w_sorted = np.take_along_axis(w_all, order, axis=-1)
    cw = np.cumsum(w_sorted, axis=-1)
    target = np.asarray(force, dtype=np.float64)[..., None]
    with np.errstate(divide="ignore", invalid="ignore"):  # empty elements: weight 0, knot -inf
        cwt = np.cumsum(np.where(w_sorted > 0, w_sorted * t_sorted, 0.0), axis=-1)
        root = (cwt - target) / cw                        # r if the first j+1 knots are active
    lower = np.concatenate([t_sorted[..., 1:], np.full((*t_sorted.shape[:-1], 1), -np.inf)],
                           axis=-1)
    valid = (cw > 0) & (root <= t_sorted) & (root >= lower)
    j = np.argmax(valid, axis=-1)
    r = np.take_along_axis(root, j[..., None], axis=-1)[..., 0]
    return np.where(np.any(valid, axis=-1), r, np.nan)


class Grip:
    """Both pads of a grasp stacked into one batched computation (the kernel of every wrench
    the model evaluates): arrays (2, E, ...) of elements, each pad's frame, centre, advance and
    anchors, and their rasters flattened into one table of bilinear coefficients of (height,
    slope x, slope y) per cell, with offsets."""

    def __init__(self, pads: tuple[Pad, Pad]) -> None:
        self.pads = pads
        e = len(pads[0].xyz)
        self.frames = np.stack([p.frame for p in pads])                       # (2, 3, 3)
        self.centres = np.stack([p.centre for p in pads])                     # (2, 3)
        self.tips = np.stack([p.xyz + np.array([0.0, 0.0, p.advance]) for p in pads])
        self.anchors = np.stack([p.anchors for p in pads])                    # (2, E, 3)
        self.k = np.array([p.k for p in pads])[:, None]                       # (2, 1)
        self.kt = np.array([p.kt for p in pads])[:, None]
        self.s = np.array([p.s for p in pads])[:, None]
        self.area = np.array([p.area for p in pads])[:, None]
        tables: list[FloatArray] = []
        offset: list[int] = []
        shapes: list[tuple[int, ...]] = []
        for p in pads:
            offset.append(int(sum(len(t) for t in tables)))
            shapes.append(p.raster.height.shape)
            tables.append(p.raster.table())
        self.table = np.concatenate(tables)                                   # (cells, 3, 4)
        self.offset = np.array(offset)[:, None]
        self.nx = np.array([sh[0] for sh in shapes])[:, None]
        self.ny = np.array([sh[1] for sh in shapes])[:, None]
        self.origin = np.stack([p.raster.origin for p in pads])[:, None, :]   # (2, 1, 2)
        self.cell = pads[0].raster.h
        self.count = e

    def sample(self, xy: FloatArray) -> FloatArray:
        """(K, 2, E, 3) bilinear height and slopes of each pad's raster at (K, 2, E, 2) points
        (NaN off it)."""
        g = (xy - self.origin) / self.cell
        g = np.where(np.isfinite(g), g, -1.0)
        i0, j0 = np.floor(g[..., 0]).astype(np.int64), np.floor(g[..., 1]).astype(np.int64)
        fx, fy = g[..., 0] - i0, g[..., 1] - j0
        ok = (i0 >= 0) & (j0 >= 0) & (i0 < self.nx - 1) & (j0 < self.ny - 1)
        cell = self.offset + np.clip(i0, 0, self.nx - 2) * (self.ny - 1) + np.clip(
            j0, 0, self.ny - 2)
        c = self.table[cell]                                                  # (..., 3, 4)
        v = c[..., 0] + c[..., 1] * fx[..., None] + c[..., 2] * fy[..., None] + c[..., 3] * (
            fx * fy)[..., None]
        return np.where(ok[..., None], v, np.nan)

    def meet(self, rotation: FloatArray, shift: FloatArray, com: FloatArray) -> Meeting:
        """:meth:`Pad.meet` of both pads at once: arrays (K, 2, E, ...)."""
        f = self.frames
        q_rot = np.matmul(np.matmul(f.transpose(0, 2, 1)[None], rotation[:, None]), f[None])
        arm = self.centres - com                                               # (2, 3)
        t = np.einsum("kij,pj->kpi", rotation, arm) - arm[None] + shift[:, None, :]
        t = np.einsum("kpi,pij->kpj", t, f)[:, :, None, :]                     # (K, 2, 1, 3)
        u0 = np.matmul(self.tips[None] - t, q_rot)                             # Q^T (ê - t)
        w = q_rot[:, :, 2, :][:, :, None, :]                                   # Q^T ẑ
        # two Newton steps on u_z(λ) = h(u_xy(λ)) along the column, from λ = 0
        field = self.sample(u0[..., :2])
        lam = _column_step(u0[..., 2], w, field, np.zeros(u0.shape[:3]))
        u = u0 + lam[..., None] * w
        field = self.sample(u[..., :2])
        lam = _column_step(u[..., 2], w, field, lam)
        nu = np.stack([-field[..., 1], -field[..., 2], np.ones(lam.shape)], axis=-1)
        nu /= np.sqrt(np.sum(nu * nu, axis=-1, keepdims=True))
        q_t = q_rot.transpose(0, 1, 3, 2)
        normal = np.matmul(nu, q_t)                                            # Q ν
        point = self.tips[None] + lam[..., None] * _UP
        slip = np.matmul(self.anchors[None], q_t) + t - point                  # Q A + t - q
        slip -= np.sum(slip * normal, axis=-1, keepdims=True) * normal
        return _meeting(lam, point, normal, slip, self.tips[None])

    def pressure(self, delta: FloatArray) -> FloatArray:
        """:meth:`Pad.pressure` of both pads' elements."""
        return _pressure(delta, self.k, self.s)

    def forces(self, m: Meeting, retract: FloatArray, mu: float
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Per element the force on the object (K, 2, E, 3, its pad's frame), the normal
        force's magnitude and the pressure load ``p A`` (K, 2, E), the pads retracted by
        ``retract`` (K,)."""
        load = self.pressure(m.delta - retract[:, None, None]) * self.area
        normal_force = load / m.cos
        stick = -(self.kt * self.area)[..., None] * m.slip
        mag = np.sqrt(np.sum(stick * stick, axis=-1))
        cap = mu * normal_force
        scale = np.where(mag > cap, cap / np.maximum(mag, 1e-300), 1.0) * (load > 0)
        return normal_force[..., None] * m.normal + scale[..., None] * stick, normal_force, load


def _meeting(lam: FloatArray, point: FloatArray, normal: FloatArray, slip: FloatArray,
             tips: FloatArray) -> Meeting:
    """The columns' :class:`Meeting` from their Newton solution ``lam``; a column off the
    object (no finite solution or normal) has no contact and nothing undefined in the sums:
    NaN depth, the pad's own normal, its point at its ``tips``, no slip."""
    off = ~np.isfinite(lam) | ~np.isfinite(normal).all(axis=-1)
    if off.any():
        lam = np.where(off, np.nan, lam)
        normal = np.where(off[..., None], _UP, normal)
        point = np.where(off[..., None], tips, point)
        slip = np.where(off[..., None], 0.0, slip)
    cos = np.maximum(normal[..., 2], COS_MIN)
    return Meeting(delta=-lam, point=point, normal=normal, cos=cos, slip=slip)


def _pressure(delta: FloatArray, k: float | FloatArray, s: float | FloatArray) -> FloatArray:
    """Normal pressure (Pa) of elements pressed ``delta`` (m; ≤ 0 or NaN: none): stiffness
    ``k`` through the soft layer's thickness ``s``, the core's stiffer beyond it."""
    d = np.where(np.isfinite(delta), np.maximum(delta, 0.0), 0.0)
    soft = np.minimum(d, s)
    return k * soft + CORE_STIFFNESS_FACTOR * k * (d - soft)


def _column_step(z: FloatArray, w: FloatArray, field: FloatArray, lam: FloatArray
                 ) -> FloatArray:
    """One Newton step of a column's meeting equation from ``lam``: the column's point at
    height ``z``, its direction ``w`` in the object's frame, the raster's (height, slopes)."""
    dg = np.maximum(w[..., 2] - field[..., 1] * w[..., 0] - field[..., 2] * w[..., 1],
                    MEET_SLOPE_MIN)
    return lam - (z - field[..., 0]) / dg


class Opening:
    """The gripper's opening as a function of the load it holds, for a batch of poses: the
    pads' knots sorted once (:func:`opening`), then :meth:`root` for any target load."""

    def __init__(self, delta: FloatArray, weight: FloatArray, layer: FloatArray) -> None:
        ok = np.isfinite(delta)
        w = np.broadcast_to(weight, delta.shape) / 2.0           # the mean over the two pads
        t_all = np.concatenate([np.where(ok, delta, -np.inf), np.where(ok, delta - layer, -np.inf)],
                               axis=-1)
        w_all = np.concatenate([np.where(ok, w, 0.0),
                                np.where(ok, (CORE_STIFFNESS_FACTOR - 1) * w, 0.0)], axis=-1)
        order = np.argsort(-t_all, axis=-1)
        self.t = np.take_along_axis(t_all, order, axis=-1)
        ws = np.take_along_axis(w_all, order, axis=-1)
        self.cw = np.cumsum(ws, axis=-1)
        self.cwt = np.cumsum(ws * np.where(ws > 0, self.t, 0.0), axis=-1)
        self.lower = np.concatenate([self.t[..., 1:], np.full((len(self.t), 1), -np.inf)],
                                    axis=-1)

    def root(self, force: FloatArray) -> FloatArray:
        """(K,) the retraction at which the mean axial pressure load is ``force`` (K,); NaN
        where no element meets the object."""
        with np.errstate(divide="ignore", invalid="ignore"):
            r = (self.cwt - np.asarray(force)[..., None]) / self.cw
        valid = (self.cw > 0) & (r <= self.t) & (r >= self.lower)
        j = np.argmax(valid, axis=-1)
        out = np.take_along_axis(r, j[:, None], axis=-1)[:, 0]
        return np.where(np.any(valid, axis=-1), out, np.nan)
