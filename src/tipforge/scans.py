"""Partial scans: an object as a depth camera sees it.

A scan is ``views`` pinhole depth cameras around the object (evenly spaced in azimuth at one
elevation, each ``distance`` from the centre of the object's bounding box and looking at it),
each casting one ray per pixel at the true mesh (:class:`tipforge.rays.RayScene`, exact to
float64). A ray's hit is moved along the ray by Gaussian depth noise of ``noise`` (m, seeded).
Each view's points get normals as a sensor's cloud would, estimated from the points alone
(open3d's principal axis of the neighbours within ``NORMAL_ESTIMATION_RADIUS_SPACINGS`` point
spacings, at most ``NORMAL_ESTIMATION_NEIGHBOURS``), turned towards the camera that saw them
(a camera sees the outside of a surface); the views are fused into one cloud, thinned to the
pipeline's sampling density (one point per voxel of side ``1 / sqrt(density)``), so a contact
area holds as many points as on a sampled mesh. Two views from opposite sides show an
object's opposite faces; one view shows none of its far side.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh

from tipforge.checks import FloatArray
from tipforge.defaults import (
    NORMAL_ESTIMATION_NEIGHBOURS,
    NORMAL_ESTIMATION_RADIUS_SPACINGS,
    SAMPLING_DENSITY,
)
from tipforge.errors import GeometryError
from tipforge.rays import RayScene
from tipforge.sampling import PointCloud, check_mesh

#: Most cameras of one scan: eight views at 45° cover a tabletop object's sides; more only
#: costs time.
MAX_VIEWS = 8


@dataclass(frozen=True)
class ScanSpec:
    """Where the cameras of a scan are and what they see; the defaults are an arm-mounted
    depth camera's.

    views
        Cameras, evenly spaced in azimuth (2: opposite sides).
    distance
        0.5 m from the object's centre: inside a consumer depth camera's working range
        (Intel RealSense D435: 0.3-3 m) at an arm's reach.
    fov_deg, width_px, height_px
        A 60° horizontal field of view over 640 × 480 pixels: 0.9 mm between rays at 0.5 m,
        about the pipeline's 1 mm sampling spacing (the D435's depth stream: 87° over 848 px).
    elevation_deg
        30°: the cameras look down at an object on a table.
    noise
        σ of the depth noise along each ray (m); 0 by default (the D435's is about 1-2 mm
        at 0.5 m: set it to ask what that noise costs).
    seed
        Seed of the noise.
    density
        Points per m² the fused cloud is thinned to (``defaults.SAMPLING_DENSITY``).
    """

    views: int
    distance: float = 0.5
    fov_deg: float = 60.0
    width_px: int = 640
    height_px: int = 480
    elevation_deg: float = 30.0
    noise: float = 0.0
    seed: int = 0
    density: float = SAMPLING_DENSITY

    def __post_init__(self) -> None:
        for name, low, high in (("views", 1, MAX_VIEWS), ("width_px", 2, 4096),
                                ("height_px", 2, 4096)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or not low <= v <= high:
                raise GeometryError(f"scan: expected {name} to be a count in {low}..{high}, "
                                    f"got {v!r}")
        for name, ok, expected in (
                ("distance", lambda v: v > 0, "> 0 m"),
                ("fov_deg", lambda v: 0 < v < 180, "in (0, 180) degrees"),
                ("elevation_deg", lambda v: -90 < v < 90, "in (-90, 90) degrees"),
                ("noise", lambda v: v >= 0, "≥ 0 m"),
                ("density", lambda v: v > 0, "> 0 per m²")):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                    or not ok(v):
                raise GeometryError(f"scan: expected {name} {expected}, got {v!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise GeometryError(f"scan: expected seed to be an integer ≥ 0, got {self.seed!r}")


@dataclass(frozen=True)
class Scan:
    """A fused partial scan: the ``cloud`` (points with normals turned towards the cameras),
    the camera positions ``eyes`` (v, 3), the point they look at ``target`` (3,), per point the
    view that saw it ``view`` (n,), and each camera's range image ``ranges`` (v, height_px,
    width_px): the distance from the eye to what its pixel's ray met, noise included, ``inf``
    where it met nothing (what tells seen free space from unseen space)."""

    cloud: PointCloud
    eyes: FloatArray
    view: np.ndarray
    target: FloatArray
    ranges: FloatArray
    spec: ScanSpec


def camera_eyes(mesh: trimesh.Trimesh, spec: ScanSpec) -> tuple[FloatArray, FloatArray]:
    """The cameras' positions (v, 3) and the point they look at (3,): the centre of the mesh's
    bounding box."""
    target = np.asarray(mesh.bounds, dtype=np.float64).mean(axis=0)
    azimuth = 2 * np.pi * np.arange(spec.views) / spec.views
    e = np.radians(spec.elevation_deg)
    unit = np.column_stack([np.cos(e) * np.cos(azimuth), np.cos(e) * np.sin(azimuth),
                            np.full(spec.views, np.sin(e))])
    return target + spec.distance * unit, target


def camera_axes(eye: FloatArray, target: FloatArray) -> FloatArray:
    """(3, 3) rows: the camera's forward, right and down axes (world z up)."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    return np.array([forward, right, np.cross(forward, right)])


def focal_px(spec: ScanSpec) -> float:
    """The pinhole's focal length in pixels."""
    return float(0.5 * spec.width_px / np.tan(np.radians(spec.fov_deg) / 2))


def pinhole_rays(eye: FloatArray, target: FloatArray, spec: ScanSpec) -> FloatArray:
    """(height_px · width_px, 3) unit directions of a pinhole camera at ``eye`` looking at
    ``target`` (world z up), one through each pixel's centre, row by row."""
    forward, right, down = camera_axes(eye, target)
    f = focal_px(spec)
    u = (np.arange(spec.width_px) + 0.5 - spec.width_px / 2) / f
    v = (np.arange(spec.height_px) + 0.5 - spec.height_px / 2) / f
    uu, vv = np.meshgrid(u, v)
    d = forward + uu.reshape(-1, 1) * right + vv.reshape(-1, 1) * down
    return np.asarray(d / np.linalg.norm(d, axis=1, keepdims=True), dtype=np.float64)


def pixels(points: FloatArray, eye: FloatArray, target: FloatArray, spec: ScanSpec
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixel each of ``points`` (n, 3) falls in: row (n,) int, column (n,) int and whether
    it is in front of the camera and inside the image (n,) bool (:func:`pinhole_rays`' model)."""
    forward, right, down = camera_axes(eye, target)
    q = points - eye
    z = q @ forward
    f = focal_px(spec)
    with np.errstate(divide="ignore", invalid="ignore"):
        col = np.floor(f * (q @ right) / z + spec.width_px / 2)
        row = np.floor(f * (q @ down) / z + spec.height_px / 2)
    inside = (z > 0) & (col >= 0) & (col < spec.width_px) & (row >= 0) & (row < spec.height_px)
    return (np.where(inside, row, 0).astype(np.int64), np.where(inside, col, 0).astype(np.int64),
            inside)


def _view_points(rays: RayScene, eye: FloatArray, target: FloatArray, spec: ScanSpec,
                 rng: np.random.Generator) -> tuple[FloatArray, FloatArray]:
    """The points one camera sees (its rays' first hits, moved along each ray by the depth
    noise) and its range image (height_px, width_px), ``inf`` where a ray met nothing."""
    d = pinhole_rays(eye, target, spec)
    face, points, _ = rays.first_hits(np.broadcast_to(eye, d.shape), d)
    seen = face >= 0
    noise = rng.normal(0.0, spec.noise, size=int(seen.sum())) if spec.noise > 0 else 0.0
    moved = np.asarray(points[seen] + np.asarray(noise).reshape(-1, 1) * d[seen],
                       dtype=np.float64)
    ranges = np.full(len(d), np.inf)
    ranges[seen] = np.linalg.norm(moved - eye, axis=1)
    return moved, ranges.reshape(spec.height_px, spec.width_px)


def _normals_towards(points: FloatArray, eye: FloatArray) -> FloatArray:
    """Normals estimated from the points alone (open3d), turned towards the camera at ``eye``."""
    import open3d

    o3d: Any = open3d
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    spacing = float(np.median(np.asarray(cloud.compute_nearest_neighbor_distance())))
    cloud.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=NORMAL_ESTIMATION_RADIUS_SPACINGS * max(spacing, 1e-9),
        max_nn=NORMAL_ESTIMATION_NEIGHBOURS))
    cloud.orient_normals_towards_camera_location(eye)
    n = np.asarray(cloud.normals, dtype=np.float64)
    return np.asarray(n / np.linalg.norm(n, axis=1, keepdims=True), dtype=np.float64)


def thinned(points: FloatArray, density: float) -> np.ndarray:
    """Indices of one point per voxel of side ``1 / sqrt(density)`` (the first in scan order):
    overlapping views count once."""
    keys = np.floor(points * np.sqrt(density)).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return np.sort(first)


def simulate_scan(mesh: trimesh.Trimesh, spec: ScanSpec, name: str = "object") -> Scan:
    """The partial scan ``spec`` of ``mesh`` (metres): see the module docstring. An object no
    camera sees (too far off for the field of view, or smaller than a pixel) is an error naming
    it."""
    check_mesh(mesh)
    rays = RayScene(mesh)
    eyes, target = camera_eyes(mesh, spec)
    rng = np.random.default_rng(spec.seed)
    points, normals, views, images = [], [], [], []
    for k, eye in enumerate(eyes):
        p, ranges = _view_points(rays, eye, target, spec, rng)
        images.append(ranges)
        if len(p) < 3:
            continue  # a view that sees (almost) nothing adds nothing
        points.append(p)
        normals.append(_normals_towards(p, eye))
        views.append(np.full(len(p), k))
    if not points:
        raise GeometryError(f"scan of {name!r}: no camera sees the object ({spec.views} views "
                            f"at {spec.distance} m, {spec.fov_deg}° field of view)")
    p, n, v = np.concatenate(points), np.concatenate(normals), np.concatenate(views)
    keep = thinned(p, spec.density)
    return Scan(cloud=PointCloud(points=p[keep], normals=n[keep]), eyes=eyes, view=v[keep],
                target=target, ranges=np.stack(images), spec=spec)
