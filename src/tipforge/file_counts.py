"""The counts a mesh or point-cloud file declares, checked before the file is read.

A PLY header (``element vertex N``), a PCD header (``POINTS N``) and a binary STL's triangle
count say how much a reader will allocate before it reads a single element: a 130-byte PLY
declaring a billion vertices made the reader fail on a terabyte allocation, one declaring 100 M
allocated 2.5 GB for a 6 KB file. Each declared count is checked against a documented bound and
against what the file's bytes can hold, and refused in one line naming the file; an OBJ or OFF
(no header that counts) is bounded by its size.
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

from tipforge.errors import GeometryError

#: Most points a cloud file may hold: 2 M. Denser clouds are thinned to the sampling density
#: anyway (about 400 points per 20 × 20 mm pad), and reading one costs its normals' estimate: a
#: 10 M-point cloud kept `catalog check` busy past 240 s at 1.85 GB here. Thin a bigger scan
#: first (e.g. Open3D's ``voxel_down_sample`` at 1 mm).
MAX_CLOUD_POINTS = 2_000_000
#: Most faces a mesh file may hold: 1 M, sixty times the shared YCB scans' 16 k faces; a 5.2 M-
#: face mesh took 4.9 GB in `catalog check` here. Decimate a bigger scan first (e.g. Open3D's
#: ``simplify_quadric_decimation`` or MeshLab's quadric edge collapse) to 1 M faces or fewer:
#: contact areas are sampled at 1 mm, coarser than such a mesh's facets.
MAX_MESH_FACES = 1_000_000
#: Largest mesh file without a header that counts (OBJ, OFF, ...): 1 M faces in OBJ text take
#: about 60 MB with their vertices; 200 MB leaves room for normals and texture coordinates.
MAX_MESH_FILE_BYTES = 200_000_000
#: Fewest bytes one element takes in a file (PLY binary: three float32 per vertex and a count
#: byte and three int32 per face; ASCII: ``0 0 0`` and a newline; a binary STL's triangle is 50
#: bytes): a count the file cannot hold is a damaged or hostile header.
MIN_ELEMENT_BYTES = {"vertex": 6, "face": 8}
STL_TRIANGLE_BYTES = 50

_PLY_ELEMENT = re.compile(rb"^element\s+(\S+)\s+(\d+)\s*$")


def _header(path: Path, limit: int = 65536) -> bytes:
    with open(path, "rb") as f:
        return f.read(limit)


def ply_counts(path: Path) -> dict[str, int]:
    """The element counts of a PLY file's header (``vertex``, ``face``, ...)."""
    counts: dict[str, int] = {}
    for line in _header(path).split(b"end_header", 1)[0].splitlines():
        m = _PLY_ELEMENT.match(line.strip())
        if m:
            counts[m.group(1).decode(errors="replace")] = int(m.group(2))
    return counts


def pcd_points(path: Path) -> int | None:
    """The ``POINTS`` count of a PCD file's header (None where it has none)."""
    for line in _header(path).split(b"\nDATA", 1)[0].splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == b"POINTS" and parts[1].isdigit():
            return int(parts[1])
    return None


def binary_stl_triangles(path: Path) -> int | None:
    """A binary STL's declared triangle count (None for an ASCII STL)."""
    head = _header(path, 84)
    if len(head) < 84 or (head[:5].lower() == b"solid" and b"facet" in _header(path, 1024)):
        return None
    return int(struct.unpack("<I", head[80:84])[0])


def _refuse(path: Path, what: str, count: int, bound: int, hint: str) -> None:
    if count > bound:
        raise GeometryError(f"{str(path)!r} declares {count:,} {what}, more than the "
                            f"{bound:,} tipforge reads{hint}")


def _fits(path: Path, what: str, count: int, each: int, header: int = 0) -> None:
    size = path.stat().st_size
    if count * each > max(size - header, 0):
        raise GeometryError(f"{str(path)!r} declares {count:,} {what}, but its {size:,} bytes "
                            f"hold at most {max(size - header, 0) // each:,} (a damaged or "
                            f"false header)")


def check_mesh_file(path: str | Path) -> None:
    """Refuse a mesh file whose declared (or, without a header, likely) size is past the
    bounds, or whose header declares more than its bytes hold; before any reader allocates."""
    p = Path(path)
    hint = (": decimate it first (e.g. Open3D's simplify_quadric_decimation) to "
            f"{MAX_MESH_FACES:,} faces or fewer")
    suffix = p.suffix.lower()
    if suffix == ".ply":
        counts = ply_counts(p)
        _refuse(p, "faces", counts.get("face", 0), MAX_MESH_FACES, hint)
        _refuse(p, "vertices", counts.get("vertex", 0), 3 * MAX_MESH_FACES, hint)
        for element, each in MIN_ELEMENT_BYTES.items():
            _fits(p, f"{element} elements", counts.get(element, 0), each)
    elif suffix == ".stl" and (n := binary_stl_triangles(p)) is not None:
        _refuse(p, "triangles", n, MAX_MESH_FACES, hint)
        if p.stat().st_size != 84 + STL_TRIANGLE_BYTES * n:
            _fits(p, "triangles", n, STL_TRIANGLE_BYTES, header=84)
    elif p.stat().st_size > MAX_MESH_FILE_BYTES:
        raise GeometryError(f"{str(p)!r} is {p.stat().st_size:,} bytes, more than the "
                            f"{MAX_MESH_FILE_BYTES:,} tipforge reads of a mesh file{hint}")


def check_cloud_file(path: str | Path) -> None:
    """Refuse a point-cloud file (PLY or PCD) that declares more points than
    ``MAX_CLOUD_POINTS`` or than its bytes hold, before any reader allocates."""
    p = Path(path)
    hint = ": thin it first (e.g. Open3D's voxel_down_sample at 1 mm)"
    if p.suffix.lower() == ".ply":
        n = ply_counts(p).get("vertex", 0)
    else:
        n = pcd_points(p) or 0
    _refuse(p, "points", n, MAX_CLOUD_POINTS, hint)
    _fits(p, "points", n, MIN_ELEMENT_BYTES["vertex"])
