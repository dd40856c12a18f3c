"""Mesh surfaces to point clouds with normals; point clouds from files.

The object ``P`` of eq. 1 is a point cloud with normals. From a mesh it is sampled at a density
in points per square metre (DESIGN.md), so a contact area holds about the same number of points
whatever the object's size.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from tipforge.checks import FloatArray, check_points, check_positive
from tipforge.defaults import (
    MAX_SURFACE_SAMPLES,
    NORMAL_ESTIMATION_NEIGHBOURS,
    NORMAL_ESTIMATION_RADIUS_SPACINGS,
    SAMPLING_DENSITY,
)
from tipforge.errors import GeometryError


@dataclass(frozen=True)
class PointCloud:
    """An object's surface as points with unit outward normals.

    Attributes
    ----------
    points : (n, 3) float
    normals : (n, 3) float, unit length
    """

    points: FloatArray
    normals: FloatArray

    def __post_init__(self) -> None:
        p = check_points(self.points, "points")
        n = check_points(self.normals, "normals")
        if p.shape != n.shape:
            raise GeometryError(
                f"Expected points and normals of the same shape, got {p.shape} and {n.shape}"
            )
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "normals", n)

    def __len__(self) -> int:
        return len(self.points)


def check_mesh(mesh: trimesh.Trimesh, name: str = "mesh") -> trimesh.Trimesh:
    """Return ``mesh`` if it is a usable triangle mesh: faces, finite vertices, non-zero area."""
    if not isinstance(mesh, trimesh.Trimesh):
        raise GeometryError(f"Expected {name} to be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0:
        raise GeometryError(f"Expected {name} with faces, got an empty mesh")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    if not np.all(np.isfinite(vertices)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))[0])
        raise GeometryError(
            f"Expected finite vertices in {name}, got {vertices[bad].tolist()} at vertex {bad}"
        )
    area = float(mesh.area)
    if not area > 0.0:
        raise GeometryError(f"Expected {name} with non-zero surface area, got {area!r} m²")
    return mesh


def centre_of_mass(mesh: trimesh.Trimesh) -> FloatArray:
    """The object's centre of mass at uniform density; where the mesh does not enclose a volume,
    the area centroid of its surface."""
    if mesh.is_watertight and mesh.is_winding_consistent and abs(float(mesh.volume)) > 0:
        return np.asarray(mesh.center_mass, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    return np.asarray(areas @ np.asarray(mesh.triangles_center) / areas.sum())


def sample_surface(
    mesh: trimesh.Trimesh,
    density: float = SAMPLING_DENSITY,
    rng: np.random.Generator | int | None = None,
) -> PointCloud:
    """Sample a mesh's surface at ``density`` points per m², with the face normals.

    Stratified by face: face ``f`` of area ``A_f`` gets ``floor(A_f·density + u_f)`` points,
    ``u_f ~ U(0, 1)``, each uniform in the triangle. The expected count is exact per face and
    the variance is much lower than plain area-weighted sampling, so γ between areas sampled at
    different places is less noisy. Deterministic given ``rng``.

    Returns
    -------
    PointCloud with (n, 3) points and (n, 3) unit normals (the faces' winding normals: a mesh
    with inconsistently wound faces gives inconsistent normals; see :func:`check_mesh`).
    """
    check_mesh(mesh)
    density = check_positive(density, "density")
    gen = np.random.default_rng(rng)
    triangles = np.asarray(mesh.triangles, dtype=np.float64)
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    expected = float(areas.sum()) * density
    if expected > MAX_SURFACE_SAMPLES:
        raise GeometryError(
            f"Expected a surface of at most {MAX_SURFACE_SAMPLES:,} samples, got "
            f"{float(areas.sum()):.3g} m² × {density:g} /m² = {expected:.3g} (extents "
            f"{[round(float(e), 3) for e in mesh.extents]} m): is the mesh's scale right?")
    counts = np.floor(areas * density + gen.random(len(areas))).astype(np.int64)
    face = np.repeat(np.arange(len(areas)), counts)
    if len(face) == 0:
        raise GeometryError(
            f"Expected at least one sample on the mesh, got none at density {density:g} /m² "
            f"over {float(mesh.area):.3g} m²; raise the density"
        )
    r1 = np.sqrt(gen.random(len(face)))
    r2 = gen.random(len(face))
    a, b, c = triangles[face, 0], triangles[face, 1], triangles[face, 2]
    points = (1.0 - r1)[:, None] * a + (r1 * (1.0 - r2))[:, None] * b + (r1 * r2)[:, None] * c
    face_normals = np.asarray(mesh.face_normals, dtype=np.float64)
    return PointCloud(points=points, normals=face_normals[face])


def check_cloud(points: ArrayLike, name: str = "point cloud") -> FloatArray:
    """``points`` of an object's cloud, checked: (n, 3) finite, at least two points, not all
    at one place (a cloud with no extent has no surface to touch). Returns them as float."""
    p = check_points(points, f"points of {name}")
    if len(p) < 2:
        raise GeometryError(f"{name}: expected at least 2 points, got {len(p)}")
    extent = float(np.max(np.ptp(p, axis=0)))
    if not extent > 0.0:
        raise GeometryError(f"{name}: every one of its {len(p)} points is at "
                            f"{p[0].round(6).tolist()}: no surface to touch")
    return p


def load_point_cloud(path: str | Path, orient_towards_outside: bool = True) -> PointCloud:
    """Read a PLY or PCD point cloud through open3d.

    When the file carries no normals they are estimated (open3d hybrid KD-tree search, radius
    ``NORMAL_ESTIMATION_RADIUS_SPACINGS`` × the median point spacing, at most
    ``NORMAL_ESTIMATION_NEIGHBOURS`` neighbours), made consistent over the cloud by open3d's
    tangent-plane propagation, and then flipped as a whole if most of them point towards the
    centroid (a closed object's outward normals point away from it).
    """
    import open3d as o3d  # heavy import (and needs libusb-1.0): only when files are read

    p = Path(path)
    if not p.is_file():
        raise GeometryError(f"Point cloud file {str(p)!r} does not exist")
    if p.suffix.lower() not in {".ply", ".pcd"}:
        raise GeometryError(f"Expected a .ply or .pcd point cloud, got {p.name!r}")
    cloud = o3d.io.read_point_cloud(p)
    points = check_cloud(np.asarray(cloud.points, dtype=np.float64), repr(str(p)))
    if not cloud.has_normals():
        spacing = float(np.median(np.asarray(cloud.compute_nearest_neighbor_distance())))
        if not spacing > 0.0:  # duplicated points: open3d's neighbour is the point itself
            raise GeometryError(f"Point cloud {str(p)!r} has coincident points only")
        radius = NORMAL_ESTIMATION_RADIUS_SPACINGS * spacing
        cloud.estimate_normals(
            o3d.geometry.KDTreeSearchParamHybrid(
                radius=radius, max_nn=NORMAL_ESTIMATION_NEIGHBOURS
            )
        )
        cloud.orient_normals_consistent_tangent_plane(NORMAL_ESTIMATION_NEIGHBOURS // 2)
    normals = np.asarray(cloud.normals, dtype=np.float64)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    if orient_towards_outside:
        normals = orient_outward(points, normals)
    return PointCloud(points=points, normals=normals)


def orient_outward(points: ArrayLike, normals: ArrayLike) -> FloatArray:
    """Flip all ``normals`` if most point towards the centroid of ``points`` (closed objects)."""
    p = check_points(points)
    n = check_points(normals, "normals")
    outward = np.sum((p - p.mean(axis=0)) * n, axis=1)
    return -n if np.count_nonzero(outward < 0) > len(p) / 2 else n
