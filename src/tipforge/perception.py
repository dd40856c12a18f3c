"""Objects as a robot perceives them: a point cloud (a file, or a simulated partial scan,
:mod:`tipforge.scans`) turned into what the planner asks of an object.

The planner (:mod:`tipforge.plan_scene`) asks three things of an object: a surface to cast its
lines on, the object's points with outward normals (the contact areas of eq. 1-2 and the
contact normals), and a solid to check the gripper's bodies against. On a mesh they are the
mesh and samples of it. On a cloud (:class:`Perceived`):

- **The points are the observed ones**, never samples of a reconstruction: a contact area
  holds only what the sensor saw.
- **A contact counts only where a point was seen**: within ``OBSERVED_SPACINGS`` point
  spacings of an observed point (:func:`observed_contacts`), moved along its line onto the
  plane of the observed points around it. No contact area is invented where no point was
  seen; the unseen side is collided with, never touched.
- **The solid is the space that may be occupied** (:attr:`Perceived.solid`):

  - *a scan, its cameras known* (:func:`carved_solid`): space carving. A point is free when a
    camera's ray passed it before meeting anything (its range image says so); every other
    point (the object, and the space hidden behind it from every camera) is possibly
    occupied, up to ``UNSEEN_REACH`` beyond the observed points. The solid's surface is the
    observed surface where it was seen and the shadow the object casts from the cameras where
    it was not, so a finger reaching behind a one-view scan collides with what may be there;
  - *a cloud file, no cameras known* (:func:`poisson_solid`): the cloud is taken to cover the
    object, and its Poisson surface (open3d, depth ``POISSON_DEPTH``) closes what holes it has
    smoothly; the plan's note says so.

Lines are cast on the solid; a crossing on the shadow is never a contact (no point was seen
there), and one on the observed surface is where the sensor saw the object.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from tipforge.checks import FloatArray
from tipforge.defaults import SAMPLING_DENSITY
from tipforge.errors import GeometryError
from tipforge.sampling import PointCloud, check_cloud, sample_surface
from tipforge.scans import Scan, pixels, simulate_scan, thinned

#: A contact is observed within this many median point spacings of an observed point: 2 (a
#: crossing between two neighbouring points is at most half a spacing from one; twice a spacing
#: leaves room for the carved surface's marching-cubes rounding, and still rejects a crossing
#: one pad width away from what was seen).
OBSERVED_SPACINGS = 2.0
#: The observed points around a contact that give its plane: within this many spacings (a
#: noisy scan's points scatter about the surface; a few dozen of them average it out).
PLANE_SPACINGS = 4.0
#: The unseen surface a contact area may reach: within 25 mm of an observed point (the default
#: pad box's depth, and more than its 14 mm half diagonal).
UNSEEN_AREA_REACH = 0.025
#: How far beyond the observed points unseen space counts as possibly occupied (m): 0.12, the
#: farthest a body of a modelled gripper reaches from its contacts (Baxter's electric gripper:
#: 44 mm blade reach and a 53 mm palm depth along the fingers, 53 mm half palm length across:
#: 110 mm). Hidden space farther than that meets no body of a grasp on observed contacts.
UNSEEN_REACH = 0.12
#: Neighbouring pixels whose ranges differ by more than this (m) lie across an outline: 5 mm
#: (a face steps that much between 0.9 mm pixels only within 10° of grazing).
OUTLINE_STEP = 0.005
#: Most cells of the carving grid: 2.5 million (a 0.34 m cube, a 10 cm object and its reach, at
#: 2.5 mm, carved in about a second per camera).
MAX_CARVE_CELLS = 2_500_000
#: Finest carving cell (m): 1.5 mm, about the point spacing of a scan at the sampling density.
CARVE_CELL_MIN = 0.0015
#: Octree depth of the Poisson surface of a cloud file: 8 (open3d's default; a 10 cm object at
#: 0.4 mm cells, finer than the 1 mm point spacing it is fitted to).
POISSON_DEPTH = 8


@dataclass(frozen=True)
class Observed:
    """What a sensor saw of an object: its ``cloud`` (points with outward normals), a KD-tree
    of the points, the ``spacing`` (m) within which a contact counts as observed, ``rule``, how
    the unseen side was treated (said in the plan's note), and ``unseen``: samples of the
    solid's surface where no point was seen, within ``UNSEEN_AREA_REACH`` of what was (a
    contact area holds them, so a pad reaching over unseen surface is scored against the
    outermost the object may be there, never against nothing)."""

    cloud: PointCloud
    tree: cKDTree
    spacing: float
    rule: str
    unseen: PointCloud

    @cached_property
    def area_cloud(self) -> PointCloud:
        """The points contact areas are extracted from: the observed ones, then the unseen
        surface's samples (built once: every pair's plan and accept test asks)."""
        return PointCloud(points=np.concatenate([self.cloud.points, self.unseen.points]),
                          normals=np.concatenate([self.cloud.normals, self.unseen.normals]))


@dataclass(frozen=True)
class Perceived:
    """An object as the planner sees it: the ``solid`` (the space that may be occupied, a
    closed mesh: lines are cast on it and the gripper is checked against it), the
    ``observed`` points (None: the solid is the object's own mesh), the ``truth`` (the true
    mesh, where one exists: plans made from a scan are judged again on it) and ``perception``
    ("mesh", "2 views", "1 view", "cloud")."""

    solid: trimesh.Trimesh
    observed: Observed | None
    truth: trimesh.Trimesh | None
    perception: str


def point_spacing(points: FloatArray) -> float:
    """The median distance from a point to its nearest neighbour (m)."""
    d, _ = cKDTree(points).query(points, k=2)
    spacing = float(np.median(d[:, 1]))
    if not spacing > 0.0:
        raise GeometryError(f"point cloud of {len(points)} points: most of them coincide "
                            f"(median spacing {spacing} m)")
    return spacing


def observed(cloud: PointCloud, solid: trimesh.Trimesh, rule: str,
             density: float = SAMPLING_DENSITY) -> Observed:
    """The :class:`Observed` of a cloud whose normals point outwards, and the ``solid`` made
    from it (its unseen surface sampled at ``density``, seeded: the same cloud gives the same
    samples)."""
    check_cloud(cloud.points)
    tree = cKDTree(cloud.points)
    spacing = OBSERVED_SPACINGS * point_spacing(cloud.points)
    samples = sample_surface(solid, density, np.random.default_rng(0))
    dist, _ = tree.query(samples.points, distance_upper_bound=UNSEEN_AREA_REACH)
    far = (dist > spacing) & np.isfinite(dist)
    return Observed(cloud=cloud, tree=tree, spacing=spacing, rule=rule,
                    unseen=PointCloud(points=samples.points[far], normals=samples.normals[far]))


def nearest_ranges(scan: Scan) -> FloatArray:
    """(v, height_px, width_px) float: each pixel's range, or at an outline (its 3 × 3
    neighbourhood's ranges spread over more than ``OUTLINE_STEP``, or some of them met
    nothing) the nearest of the neighbourhood's (:func:`free_margin`)."""
    from scipy.ndimage import maximum_filter, minimum_filter

    low = minimum_filter(scan.ranges, size=(1, 3, 3), mode="nearest")
    high = maximum_filter(scan.ranges, size=(1, 3, 3), mode="nearest")
    with np.errstate(invalid="ignore"):  # inf - inf where a neighbourhood met nothing at all
        outline = ~(high - low <= OUTLINE_STEP)
    return np.asarray(np.where(outline, low, scan.ranges))


def free_margin(scan: Scan, points: FloatArray, ranges: FloatArray | None = None
                ) -> FloatArray:
    """(n,) float: how far in front of what the cameras saw each point is, along the best
    camera's ray (m): > 0 free (some camera's rays passed it before meeting anything, ``inf``
    where they met nothing at all), ≤ 0 possibly occupied (behind the surface from every
    camera that sees its place, or outside every camera's image). At an object's outline a
    pixel's range is the nearest of its 3 × 3 neighbourhood's: a pixel's one ray stands for its
    whole footprint, and a point just inside an outline may fall in a pixel whose centre ray
    missed the object
    (``ranges``: :func:`nearest_ranges` of the scan, computed once by a caller that asks
    often)."""
    near = nearest_ranges(scan) if ranges is None else ranges
    best = np.full(len(points), -np.inf)
    for k, eye in enumerate(scan.eyes):
        row, col, inside = pixels(points, eye, scan.target, scan.spec)
        seen_range = near[k][row, col]
        margin = np.where(inside, seen_range - np.linalg.norm(points - eye, axis=1), -np.inf)
        best = np.maximum(best, margin)
    return best


def carved_solid(scan: Scan, reach: float = UNSEEN_REACH,
                 max_cells: int = MAX_CARVE_CELLS) -> trimesh.Trimesh:
    """The space a scan leaves possibly occupied, as a closed mesh (space carving).

    Over a grid ``reach`` beyond the observed points' bounding box, at the finest cell that
    keeps it within ``max_cells`` (at least ``CARVE_CELL_MIN``), :func:`free_margin` clipped to
    two cells is the signed distance along the cameras' rays to the possibly occupied space;
    marching cubes (scikit-image) at twice the scan's depth noise σ gives its surface, sub-cell
    accurate where the object was seen: a point counts as free only where a camera saw at
    least 2σ past it (a noisy range that fell behind the surface does not carve into the
    object). The grid's border counts as free, so the solid is closed there."""
    from skimage.measure import marching_cubes

    pts = scan.cloud.points
    lo, hi = pts.min(axis=0) - reach, pts.max(axis=0) + reach
    cell = max(CARVE_CELL_MIN, float(np.prod(hi - lo) / max_cells) ** (1 / 3))
    shape = tuple(int(n) for n in np.ceil((hi - lo) / cell).astype(np.int64) + 1)
    axes = [lo[i] + cell * np.arange(shape[i]) for i in range(3)]
    level = 2.0 * scan.spec.noise
    clip = 2.0 * cell + level
    field = np.empty(shape)
    near = nearest_ranges(scan)
    gy, gz = np.meshgrid(axes[1], axes[2], indexing="ij")
    for i, x in enumerate(axes[0]):  # a slab at a time: memory bounded by one slab's points
        slab = np.column_stack([np.full(gy.size, x), gy.ravel(), gz.ravel()])
        field[i] = np.clip(free_margin(scan, slab, near), -clip, clip).reshape(gy.shape)
    # a value exactly at the level makes marching cubes emit degenerate triangles
    field[field == level] = level + 1e-3 * cell
    padded = np.pad(field, 1, constant_values=clip)
    if not (padded < level).any():  # marching cubes needs the level crossed somewhere
        raise GeometryError(f"scan of {len(pts)} points: no cell of its {cell * 1e3:.1f} mm "
                            f"carving grid is occupied (an object thinner than a cell)")
    verts, faces, _, _ = marching_cubes(padded, level=level, spacing=(cell, cell, cell))
    solid = trimesh.Trimesh(vertices=verts + (lo - cell), faces=faces, process=True)
    if solid.volume < 0:
        solid.invert()
    return solid


def poisson_solid(cloud: PointCloud, depth: int = POISSON_DEPTH) -> trimesh.Trimesh:
    """A closed surface through a cloud with outward normals: open3d's screened Poisson
    reconstruction at octree ``depth``, its winding made outward."""
    import open3d

    o3d: Any = open3d
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points))
    pcd.normals = o3d.utility.Vector3dVector(cloud.normals)
    try:
        mesh, _ = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(pcd, depth=depth)
    except RuntimeError as exc:  # too few points, or all in one plane
        first = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else "no message"
        raise GeometryError(f"point cloud of {len(cloud)} points: no Poisson surface through "
                            f"it (open3d: {first})") from None
    solid = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64),
                            faces=np.asarray(mesh.triangles, dtype=np.int64), process=True)
    if len(solid.faces) == 0:
        raise GeometryError(f"point cloud of {len(cloud)} points: its Poisson surface is empty")
    if solid.volume < 0:
        solid.invert()
    return solid


def views_label(count: int) -> str:
    return f"{count} view" + ("" if count == 1 else "s")


def unseen_reach(gripper: Any) -> float:
    """How far beyond the observed points a scan's unseen space counts as possibly occupied for
    a gripper (:class:`tipforge.gripper.GripperSpec`; None: ``UNSEEN_REACH``): the farthest its
    bodies reach from the contacts, the fingers and palm along the approach and half the palm
    across it, plus its approach clearance."""
    if gripper is None:
        return UNSEEN_REACH
    along = gripper.blade_reach + gripper.palm_depth
    return float(np.hypot(along, gripper.palm_length / 2) + gripper.clearance)


def perceive_scan(scan: Scan, truth: trimesh.Trimesh | None = None,
                  reach: float = UNSEEN_REACH) -> Perceived:
    """A scan as the planner sees it: the carved solid (unseen space within ``reach`` of the
    observed points' bounding box) and the scan's points."""
    count = len(scan.eyes)
    rule = (f"seen from {views_label(count)}: contacts only on observed points, the space "
            f"hidden from every camera counted as occupied")
    solid = carved_solid(scan, reach)
    return Perceived(solid=solid, observed=observed(scan.cloud, solid, rule, scan.spec.density),
                     truth=truth, perception=views_label(count))


def perceive_cloud(cloud: PointCloud, truth: trimesh.Trimesh | None = None,
                   density: float = SAMPLING_DENSITY) -> Perceived:
    """A cloud file as the planner sees it: its Poisson surface and the file's points (the
    surface's unseen part sampled at ``density``)."""
    rule = ("a point cloud without camera poses, taken to cover the object: contacts only on "
            "its points, the gripper checked against its Poisson surface")
    solid = poisson_solid(cloud)
    return Perceived(solid=solid, observed=observed(cloud, solid, rule, density), truth=truth,
                     perception="cloud")


def perceive_mesh(mesh: trimesh.Trimesh) -> Perceived:
    """A mesh as the planner sees it: itself, and its own truth."""
    return Perceived(solid=mesh, observed=None, truth=mesh, perception="mesh")


@dataclass(frozen=True)
class ObservedContacts:
    """Contacts checked against what was seen: which are ``observed`` (n,) bool, and the
    ``points`` (n, 3) moved along their lines onto the plane of the observed points near them
    (unchanged where not observed)."""

    observed: np.ndarray
    points: FloatArray


def observed_contacts(seen: Observed, points: FloatArray, directions: FloatArray
                      ) -> ObservedContacts:
    """Which of the contacts ``points`` (n, 3), found on lines along ``directions`` (n, 3),
    lie on observed surface (an observed point within ``seen.spacing``), and those moved along
    their line onto the plane of the observed points within ``PLANE_SPACINGS`` point spacings
    (their mean point and mean normal; by at most ``seen.spacing``): the carved or
    reconstructed surface the line crossed is within a cell of the points, the points are what
    was measured."""
    dist, _ = seen.tree.query(points, distance_upper_bound=seen.spacing)
    ok = np.isfinite(dist)
    moved = points.copy()
    radius = PLANE_SPACINGS * seen.spacing / OBSERVED_SPACINGS
    todo = np.flatnonzero(ok)
    for k, near in zip(todo, seen.tree.query_ball_point(points[todo], radius), strict=True):
        if len(near) < 3:
            continue
        centre = seen.cloud.points[near].mean(axis=0)
        normal = seen.cloud.normals[near].mean(axis=0)
        along = float(normal @ directions[k])
        if abs(along) < GRAZING_COSINE * float(np.linalg.norm(normal)):
            continue  # a line grazing the plane: moving along it would slide the contact away
        shift = float(normal @ (centre - points[k])) / along
        moved[k] = points[k] + np.clip(shift, -seen.spacing, seen.spacing) * directions[k]
    return ObservedContacts(observed=ok, points=moved)


#: A contact's line meeting the observed points' plane at a cosine below this (0.2: beyond
#: 78°) grazes it, and the contact is not moved onto the plane.
GRAZING_COSINE = 0.2


def file_cloud(obj: Any, density: float = SAMPLING_DENSITY) -> PointCloud:
    """A ``cloud:`` entry's points in metres; a file much denser than ``density`` (its median
    point spacing under a third of ``1 / sqrt(density)``; a cloud sampled at the density has
    about half) thinned to it, one point per voxel of side ``1 / sqrt(density)`` as a scan is,
    so a contact area holds about as many points as on a sampled mesh. A bad file raises a
    :class:`GeometryError` naming the object."""
    from tipforge.sampling import load_point_cloud

    try:
        cloud = load_point_cloud(obj.cloud.path, scale=obj.cloud.scale)
        if point_spacing(cloud.points) >= 1.0 / (3.0 * np.sqrt(density)):
            return cloud
    except GeometryError as exc:
        raise GeometryError(f"object {obj.name!r}: {exc}") from exc
    keep = thinned(cloud.points, density)
    return PointCloud(points=cloud.points[keep], normals=cloud.normals[keep])


def object_scan(obj: Any, density: float = SAMPLING_DENSITY) -> tuple[Scan, trimesh.Trimesh]:
    """A ``views:`` entry's simulated scan of its mesh or shape, its cloud thinned to
    ``density``, and that mesh."""
    from dataclasses import replace

    from tipforge.shapes import build_mesh

    mesh = build_mesh(obj)
    try:
        return simulate_scan(mesh, replace(obj.views, density=density), obj.name), mesh
    except GeometryError as exc:
        raise GeometryError(f"object {obj.name!r}: {exc}") from exc


def perceive_object(obj: Any, density: float = SAMPLING_DENSITY,
                    reach: float = UNSEEN_REACH) -> Perceived:
    """A catalog object (:class:`tipforge.catalog.CatalogObject`) as the planner sees it: a
    ``cloud:`` entry's file, a ``views:`` entry's simulated scan of its mesh or shape (judged
    on that mesh), or the mesh itself; clouds at ``density``, a scan's unseen space within
    ``reach`` (:func:`unseen_reach`). A bad object raises a :class:`GeometryError` naming
    it."""
    from tipforge.shapes import build_mesh

    if obj.cloud is None and obj.views is None:
        return perceive_mesh(build_mesh(obj))
    try:
        if obj.cloud is not None:
            return perceive_cloud(file_cloud(obj, density), density=density)
        scan, mesh = object_scan(obj, density)
        return perceive_scan(scan, mesh, reach)
    except GeometryError as exc:
        if str(exc).startswith(f"object {obj.name!r}"):
            raise
        raise GeometryError(f"object {obj.name!r}: {exc}") from exc


def perception_of(obj: Any) -> str:
    """How a catalog object is seen, from its entry alone (:attr:`Perceived.perception`)."""
    if obj.cloud is not None:
        return "cloud"
    return "mesh" if obj.views is None else views_label(obj.views.views)


def object_mesh(obj: Any) -> trimesh.Trimesh:
    """The mesh that stands for a catalog object where one is drawn or weighed: its true mesh
    (a ``views:`` entry's too), or a cloud file's Poisson surface (built alone: drawing needs
    no unseen-surface samples)."""
    from tipforge.shapes import build_mesh

    if obj.cloud is None:
        return build_mesh(obj)
    cloud = file_cloud(obj)  # its errors name the object
    try:
        return poisson_solid(cloud)
    except GeometryError as exc:
        raise GeometryError(f"object {obj.name!r}: {exc}") from exc
