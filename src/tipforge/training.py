"""Training contact areas: catalog objects with example grasps → contact areas (eq. 1-2).

Each catalog contact is snapped onto the object's mesh; its normal is the mean of the distinct
normals of the faces touching the snapped point (the bisector at an edge, the body diagonal at a
box corner, the face normal elsewhere) unless the catalog gives one. The object is sampled into a
point cloud at a density per m², seeded per object, and each contact's area is extracted.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import trimesh

from tipforge.catalog import Catalog, CatalogObject, Contact
from tipforge.checks import FloatArray, check_vector
from tipforge.contact import ContactArea, TipShape, extract_area
from tipforge.defaults import (
    FACING_FILTER,
    MIN_AREA_POINTS,
    ON_SURFACE_TOL,
    SAMPLING_DENSITY,
    TOUCH_TOL,
)
from tipforge.errors import GeometryError, TipforgeError
from tipforge.sampling import PointCloud, sample_surface
from tipforge.shapes import build_mesh


@dataclass(frozen=True)
class TrainingArea:
    """One example contact's area, with where it came from.

    ``center``, ``normal`` and ``pointing`` are world (object) coordinates, (3,) float.
    """

    area_id: int
    object: str
    grasp: str
    finger: int
    label: str
    center: FloatArray
    normal: FloatArray
    pointing: FloatArray
    area: ContactArea


def object_seed(seed: int, name: str) -> np.random.Generator:
    """A generator for one object: depends on the run seed and the object's name only, so
    adding or reordering catalog objects does not change another object's samples."""
    return np.random.default_rng([int(seed), zlib.crc32(name.encode("utf-8"))])


def snap_to_surface(mesh: trimesh.Trimesh, point: Sequence[float]) -> tuple[FloatArray, FloatArray,
                                                                              float]:
    """Closest point on ``mesh`` to ``point``, the contact normal there, and the distance.

    The normal is the normalised sum of the distinct unit normals of the faces within
    ``TOUCH_TOL`` of the closest point: inside a face, that face's normal; on an edge, the
    bisector; at a box corner, the body diagonal. Brute force over all faces (vectorised): a
    catalog has a handful of contacts per object.
    """
    p = check_vector(point, "contact point", nonzero=False)
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    closest = trimesh.triangles.closest_point(tri, np.repeat(p[None, :], len(tri), axis=0))
    dist = np.linalg.norm(closest - p, axis=1)
    best = int(np.argmin(dist))
    q = closest[best]
    touching = np.linalg.norm(closest - q, axis=1) <= TOUCH_TOL
    normals = np.asarray(mesh.face_normals, dtype=np.float64)[touching]
    distinct = np.unique(np.round(normals, 6), axis=0)
    n = distinct.sum(axis=0)
    if not np.linalg.norm(n) > 0:
        raise GeometryError(f"contact normal at {q.tolist()} is undefined (opposing faces)")
    return q, n / np.linalg.norm(n), float(dist[best])


def contact_on_mesh(mesh: trimesh.Trimesh, contact: Contact, where: str) -> tuple[FloatArray,
                                                                                   FloatArray]:
    """Snapped contact point and outward normal of a catalog contact; ``where`` names it."""
    q, n, dist = snap_to_surface(mesh, contact.point)
    if dist > ON_SURFACE_TOL:
        raise GeometryError(
            f"{where}: point {list(contact.point)} is {dist * 1e3:.2f} mm from the surface "
            f"(at most {ON_SURFACE_TOL * 1e3:g} mm)"
        )
    if contact.normal is not None:
        n = np.asarray(contact.normal, dtype=np.float64)
        n = n / np.linalg.norm(n)
    return q, n


def contact_on_cloud(cloud: PointCloud, contact: Contact, where: str
                     ) -> tuple[FloatArray, FloatArray]:
    """A catalog contact on an observed cloud: snapped to the nearest point (within
    ``ON_SURFACE_TOL``: a contact where the sensor saw nothing is an error naming it), its
    normal the mean of the observed normals within ``CLOUD_NORMAL_RADIUS`` (on an edge, about
    the bisector, as on a mesh) unless the catalog gives one."""
    from scipy.spatial import cKDTree

    tree = cKDTree(cloud.points)
    p = check_vector(contact.point, "contact point", nonzero=False)
    dist, k = tree.query(p)
    if dist > ON_SURFACE_TOL:
        raise GeometryError(
            f"{where}: point {list(contact.point)} is {dist * 1e3:.2f} mm from the nearest "
            f"observed point (at most {ON_SURFACE_TOL * 1e3:g} mm: the cloud has no point there)")
    q = cloud.points[int(k)]
    if contact.normal is not None:
        n = np.asarray(contact.normal, dtype=np.float64)
        return q, n / np.linalg.norm(n)
    n = cloud.normals[tree.query_ball_point(q, CLOUD_NORMAL_RADIUS)].mean(axis=0)
    if not np.linalg.norm(n) > 0:
        raise GeometryError(f"{where}: the observed normals at {q.tolist()} cancel out")
    return q, n / np.linalg.norm(n)


#: The observed normals averaged into a training contact's normal on a cloud: within 2 mm
#: (two point spacings at the sampling density; a flat face's noise averages out, an edge's
#: two faces give their bisector).
CLOUD_NORMAL_RADIUS = 0.002


def object_areas(
    obj: CatalogObject,
    tip: TipShape,
    first_id: int = 0,
    density: float = SAMPLING_DENSITY,
    seed: int = 0,
    facing: bool = FACING_FILTER,
    min_points: int = MIN_AREA_POINTS,
) -> list[TrainingArea]:
    """All contact areas of one training object's example grasps, ids from ``first_id``: on
    samples of its mesh, or on its observed points (a ``cloud:`` file, a ``views:`` scan)."""
    from tipforge.perception import file_cloud, object_scan

    mesh: trimesh.Trimesh | None = None
    if obj.cloud is not None:
        cloud = file_cloud(obj, density)
    elif obj.views is not None:
        cloud = object_scan(obj, density)[0].cloud
    else:
        mesh = build_mesh(obj)
        cloud = sample_surface(mesh, density, object_seed(seed, obj.name))
    out: list[TrainingArea] = []
    for grasp in obj.grasps:
        for finger, contact in enumerate(grasp.contacts):
            where = f"object {obj.name!r}, grasp {grasp.name!r}, contact {finger}"
            center, normal = (contact_on_mesh(mesh, contact, where) if mesh is not None
                              else contact_on_cloud(cloud, contact, where))
            try:
                area = extract_area(cloud.points, cloud.normals, center, normal,
                                    contact.pointing, tip, facing=facing, min_points=min_points)
            except TipforgeError as exc:
                raise type(exc)(f"{where}: {exc}") from exc
            out.append(TrainingArea(
                area_id=first_id + len(out), object=obj.name, grasp=grasp.name, finger=finger,
                label=contact.label, center=center, normal=normal,
                pointing=np.asarray(contact.pointing, dtype=np.float64), area=area,
            ))
    return out


def catalog_areas(
    catalog: Catalog,
    tip: TipShape,
    density: float = SAMPLING_DENSITY,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> list[TrainingArea]:
    """Contact areas of every example grasp of a catalog, ids 0..N-1 in catalog order."""
    areas: list[TrainingArea] = []
    for obj in catalog.objects:
        if not obj.grasps:
            continue
        if progress is not None:
            progress(obj.name)
        areas.extend(object_areas(obj, tip, len(areas), density, seed))
    return areas
