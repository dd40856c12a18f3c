"""Mesh surfaces to point clouds with normals; point clouds from files.

The object ``P`` of eq. 1 is a point cloud with normals. From a mesh it is sampled at a density
in points per square metre (DESIGN.md), so a contact area holds about the same number of points
whatever the object's size.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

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
from tipforge.file_counts import check_cloud_file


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


#: One cloud file read at a time: a read's open3d log is caught by swapping ``sys.stdout``, which
#: every thread shares (see _read_cloud).
_READ_LOCK = threading.Lock()
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
#: open3d's "[Open3D WARNING] " tag and the "(function signature) file.cpp:19: " of its errors
_OPEN3D_PREFIX = re.compile(r"\[Open3D \w+\]\s*(?:\(.*\)\s+\S+:\d+:\s*)?")


def _open3d_message(text: str) -> str:
    """open3d's log or error text as one bounded line: colours and source locations dropped."""
    lines = (_OPEN3D_PREFIX.sub("", _ANSI.sub("", line)).strip() for line in text.splitlines())
    message = "; ".join(line for line in lines if line)
    return message if len(message) <= 200 else message[:197] + "..."


class _ThreadLog(io.StringIO):
    """``sys.stdout`` while one thread reads a file: that thread's writes are kept, every other
    thread's go on to the stream it replaces."""

    def __init__(self, stream: TextIO | None) -> None:
        super().__init__()
        self.stream, self.thread = stream, threading.get_ident()

    def write(self, text: str) -> int:
        if threading.get_ident() == self.thread:
            return super().write(text)
        return self.stream.write(text) if self.stream is not None else len(text)

    def flush(self) -> None:
        if self.stream is not None:
            self.stream.flush()


def _read_cloud(path: Path) -> tuple[Any, str]:
    """open3d's cloud of the file and what open3d warned while reading it ("" when nothing).

    open3d's reader returns a cloud whatever happened: empty when it cannot parse the header,
    and, when the data ends early or a value does not parse, one of the declared size whose
    unread points are uninitialised memory (finite garbage, no check on the values can tell).
    Only its log says so, which its Python binding prints through ``sys.stdout``: caught here,
    at warning level whatever the verbosity is set to. Non-finite points are kept
    (``remove_nan_points``, ``remove_infinite_points``) so that they are refused, not dropped.
    """
    import open3d as o3d  # heavy import (and needs libusb-1.0): only when files are read

    with _READ_LOCK:
        log = _ThreadLog(sys.stdout)
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Warning), \
                contextlib.redirect_stdout(log), _c_stderr() as c_lines:
            cloud = o3d.io.read_point_cloud(path, remove_nan_points=False,
                                            remove_infinite_points=False)
    said = "; ".join(filter(None, [_open3d_message(log.getvalue()),
                                   *(line for line in c_lines if line.startswith("RPly"))]))
    return cloud, said


@contextlib.contextmanager
def _c_stderr() -> Iterator[list[str]]:
    """Catch what C code writes to file descriptor 2 while the block runs, into the list it
    yields (filled when the block ends): open3d's PLY reader (RPly) prints its errors there,
    past Python's ``sys.stderr``, so they came out as stray lines beside the one-line error.
    What is not RPly's is written back to stderr."""
    import tempfile

    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            text = caught.read().decode("utf-8", "replace")
            lines.extend(line.strip() for line in text.splitlines() if line.strip())
            rest = "".join(f"{line}\n" for line in text.splitlines()
                           if line.strip() and not line.strip().startswith("RPly"))
            if rest:
                os.write(2, rest.encode())


def _ascii_pcd_problem(path: Path) -> str:
    """What is wrong with the data of an ASCII PCD file, "" when nothing (or when it is no ASCII
    PCD). open3d's ASCII PCD reader reports none of it: rows missing at the end leave points of
    uninitialised memory, a row of too few values is skipped likewise, a word reads as 0."""
    with path.open("rb") as file:
        header: dict[str, list[str]] = {}
        for raw in file:
            key, _, rest = raw.decode("ascii", "replace").strip().partition(" ")
            if key and not key.startswith("#"):
                header[key.upper()] = rest.split()
            if key.upper() == "DATA":
                break
        if header.get("DATA") != ["ascii"]:
            return ""
        try:
            declared = int(header["POINTS"][0])
            values = sum(int(c) for c in header.get("COUNT", ["1"] * len(header["FIELDS"])))
        except (KeyError, IndexError, ValueError):
            return ""  # a header open3d refuses itself
        rows = 0
        for raw in file:
            tokens = raw.split()
            if not tokens:
                continue
            rows += 1
            if len(tokens) != values:
                return f"data row {rows} holds {len(tokens)} values, the header declares {values}"
            try:
                for token in tokens:
                    float(token)
            except ValueError:
                word = token[:20].decode("ascii", "replace")
                return f"data row {rows} holds {word!r}, not a number"
    if rows != declared:
        return f"{rows} data rows where the header declares POINTS {declared}"
    return ""


def load_point_cloud(path: str | Path, orient_towards_outside: bool = True,
                     scale: float = 1.0) -> PointCloud:
    """Read a PLY or PCD point cloud through open3d; its points multiplied by ``scale`` (> 0:
    what brings the file's unit to metres).

    When the file carries no normals they are estimated (open3d hybrid KD-tree search, radius
    ``NORMAL_ESTIMATION_RADIUS_SPACINGS`` × the median point spacing, at most
    ``NORMAL_ESTIMATION_NEIGHBOURS`` neighbours), made consistent over the cloud by open3d's
    tangent-plane propagation, and then flipped as a whole if most of them point towards the
    centroid (a closed object's outward normals point away from it).

    Raises
    ------
    GeometryError in one line naming the file: no such file, not .ply or .pcd, a file open3d
    cannot read (or not to its end), no points, non-finite coordinates, fewer than two points,
    all points at one place, normals in the file that are not finite non-zero vectors, or
    normals that cannot be estimated and oriented (too few points, or all in one plane).
    """
    import open3d as o3d

    p = Path(path)
    name = f"point cloud {str(p)!r}"
    if not isinstance(scale, int | float) or isinstance(scale, bool) or not np.isfinite(scale) \
            or not scale > 0:
        raise GeometryError(f"{name}: expected a scale > 0, got {scale!r}")
    if not p.is_file():
        raise GeometryError(f"Point cloud file {str(p)!r} does not exist")
    if p.suffix.lower() not in {".ply", ".pcd"}:  # catalog.CLOUD_SUFFIXES
        raise GeometryError(f"Expected a .ply or .pcd point cloud, got {p.name!r}")
    check_cloud_file(p)  # what the file declares, before open3d allocates for it
    cloud, raw = _read_points(p, name)
    # scaled before the checks: a scale can take points beyond float's range or to one place
    points = check_cloud(raw * float(scale), name)
    cloud.points = o3d.utility.Vector3dVector(points)
    _check_or_estimate_normals(cloud, len(points), name)
    normals = np.asarray(cloud.normals, dtype=np.float64)
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    if orient_towards_outside:
        normals = orient_outward(points, normals)
    return PointCloud(points=points, normals=normals)


def _read_points(p: Path, name: str) -> tuple[Any, FloatArray]:
    """open3d's cloud of file ``p`` and its points, refused where open3d could not read the file
    to its end or a point is not finite."""
    cloud, warned = _read_cloud(p)
    raw = np.asarray(cloud.points, dtype=np.float64)
    if len(raw) == 0:
        why = f" (open3d: {warned})" if warned else ""
        raise GeometryError(f"{name} holds no readable points{why}")
    if warned:
        raise GeometryError(f"{name}: open3d could not read it to its end (open3d: {warned}): "
                            f"a truncated or malformed file; its {len(raw)} points are not "
                            f"all from the file")
    damaged = _ascii_pcd_problem(p) if p.suffix.lower() == ".pcd" else ""
    if damaged:
        raise GeometryError(f"{name}: a damaged ASCII PCD file ({damaged}): open3d's "
                            f"{len(raw)} points are not all from the file")
    bad = ~np.all(np.isfinite(raw), axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise GeometryError(f"{name}: {int(bad.sum())} of its {len(raw)} points have non-finite "
                            f"coordinates (the first: {raw[first].tolist()} at point {first})")
    return cloud, raw


def _check_or_estimate_normals(cloud: Any, count: int, name: str) -> None:
    """The file's normals checked (finite, non-zero), or, without any, estimated and made
    consistent (:func:`load_point_cloud`), on open3d's ``cloud`` in place."""
    import open3d as o3d

    if cloud.has_normals():
        normals = np.asarray(cloud.normals, dtype=np.float64)
        length = np.linalg.norm(normals, axis=1)
        unusable = ~(np.isfinite(length) & (length > 0))
        if unusable.any():
            raise GeometryError(f"{name}: {int(unusable.sum())} of its {len(normals)} normals "
                                f"are not finite non-zero vectors (the first at point "
                                f"{int(np.flatnonzero(unusable)[0])})")
    else:
        spacing = float(np.median(np.asarray(cloud.compute_nearest_neighbor_distance())))
        if not spacing > 0.0:  # open3d's nearest neighbour of a repeated point is its twin
            raise GeometryError(f"{name}: most of its {count} points repeat another one "
                                f"exactly (median spacing 0): no neighbourhood to estimate "
                                f"normals from; remove the duplicates")
        radius = NORMAL_ESTIMATION_RADIUS_SPACINGS * spacing
        cloud.estimate_normals(
            o3d.geometry.KDTreeSearchParamHybrid(
                radius=radius, max_nn=NORMAL_ESTIMATION_NEIGHBOURS
            )
        )
        try:
            cloud.orient_normals_consistent_tangent_plane(NORMAL_ESTIMATION_NEIGHBOURS // 2)
        except RuntimeError as exc:  # its Delaunay graph needs ≥ 4 points, not in one plane
            why = _open3d_message(str(exc)).split(". ")[0]  # Qhull's advice on options follows
            raise GeometryError(
                f"{name}: its {count} points give no consistent normal orientation "
                f"(open3d: {why}): too few, or all in one plane or on one line; store normals "
                f"in the file") from None


def orient_outward(points: ArrayLike, normals: ArrayLike) -> FloatArray:
    """Flip all ``normals`` if most point towards the centroid of ``points`` (closed objects)."""
    p = check_points(points)
    n = check_points(normals, "normals")
    outward = np.sum((p - p.mean(axis=0)) * n, axis=1)
    return -n if np.count_nonzero(outward < 0) > len(p) / 2 else n
