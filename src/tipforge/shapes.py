"""Catalog objects to meshes: procedural shapes (trimesh primitives, manifold3d booleans) and
mesh files."""

from __future__ import annotations

from typing import Any

import numpy as np
import trimesh

from tipforge.catalog import CatalogObject
from tipforge.errors import GeometryError
from tipforge.file_counts import check_mesh_file
from tipforge.sampling import check_mesh


def _primitive(spec: dict[str, Any]) -> trimesh.Trimesh:
    kind = spec["type"]
    if kind == "box":
        mesh = trimesh.creation.box(extents=spec["extents"])
    elif kind == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=spec["subdivisions"],
                                          radius=spec["radius"])
    elif kind == "ellipsoid":
        mesh = trimesh.creation.icosphere(subdivisions=spec["subdivisions"], radius=1.0)
        mesh.apply_scale(spec["radii"])
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=spec["radius"], height=spec["height"],
                                         sections=spec["sections"])
    elif kind == "prism":
        mesh = trimesh.creation.cylinder(radius=spec["radius"], height=spec["height"],
                                         sections=spec["sides"])
    elif kind == "cone":
        mesh = trimesh.creation.cone(radius=spec["radius"], height=spec["height"],
                                     sections=spec["sections"])
    elif kind == "capsule":
        mesh = trimesh.creation.capsule(radius=spec["radius"], height=spec["height"],
                                        count=[spec["sections"], spec["sections"]])
    elif kind == "torus":
        mesh = trimesh.creation.torus(major_radius=spec["major_radius"],
                                      minor_radius=spec["minor_radius"],
                                      major_sections=spec["sections"],
                                      minor_sections=max(3, spec["sections"] // 2))
    elif kind in ("union", "difference", "intersection"):
        parts = [build_shape(p) for p in spec["parts"]]
        op = getattr(trimesh.boolean, kind)
        mesh = op(parts, engine="manifold")
    else:  # the catalog schema admits only the kinds above
        raise GeometryError(f"unknown shape type {kind!r}")
    return mesh


def build_shape(spec: dict[str, Any]) -> trimesh.Trimesh:
    """A validated shape mapping (see :mod:`tipforge.catalog`) to a watertight mesh."""
    mesh = _primitive(spec)
    if "rotate" in spec:
        r = spec["rotate"]
        mesh.apply_transform(trimesh.transformations.rotation_matrix(
            np.deg2rad(r["degrees"]), r["axis"]))
    if "translate" in spec:
        mesh.apply_translation(spec["translate"])
    return mesh


#: Key of a mesh's ``metadata`` set where :func:`build_mesh` turned its faces outward (the file
#: has them all pointing inward: a closed mesh of negative volume).
TURNED_OUTWARD = "tipforge_turned_outward"


def build_mesh(obj: CatalogObject) -> trimesh.Trimesh:
    """The mesh of a catalog object, in metres; checked by :func:`check_mesh`. A closed mesh
    file whose faces all point inward is turned outward (``metadata[TURNED_OUTWARD]``).

    Raises ``GeometryError`` naming the object when the file cannot be read or the mesh is
    empty or degenerate.
    """
    if obj.shape is not None:
        mesh = build_shape(obj.shape)
    elif obj.mesh is not None:
        try:  # what the file declares, before a reader allocates for it
            check_mesh_file(obj.mesh.path)
        except (GeometryError, OSError) as exc:
            why = exc if isinstance(exc, GeometryError) else f"cannot read it: {exc.strerror}"
            raise GeometryError(f"object {obj.name!r}: mesh file: {why}") from None
        try:
            # trimesh's processing silently drops non-finite vertices: look at them unprocessed
            raw = trimesh.load(obj.mesh.path, force="mesh", process=False)
            loaded = trimesh.load(obj.mesh.path, force="mesh")
        except Exception as exc:  # trimesh raises many types for unreadable files
            raise GeometryError(
                f"object {obj.name!r}: cannot read mesh file {str(obj.mesh.path)!r}: {exc}"
            ) from exc
        if not isinstance(loaded, trimesh.Trimesh) or not isinstance(raw, trimesh.Trimesh):
            raise GeometryError(
                f"object {obj.name!r}: mesh file {str(obj.mesh.path)!r} holds no triangle mesh"
            )
        bad = int((~np.isfinite(np.asarray(raw.vertices))).any(axis=1).sum())
        if bad:
            raise GeometryError(
                f"object {obj.name!r}: mesh file {str(obj.mesh.path)!r} has {bad} of "
                f"{len(raw.vertices)} vertices with non-finite coordinates")
        mesh = loaded
        if obj.mesh.scale != 1.0:
            mesh.apply_scale(obj.mesh.scale)
        if mesh.is_watertight and mesh.is_winding_consistent and float(mesh.volume) < 0:
            # every face points inward (a negative enclosed volume): the normals, the samples'
            # normals and the rays all assume outward faces, so turn them and say so
            mesh.invert()
            mesh.metadata[TURNED_OUTWARD] = True
    else:
        raise GeometryError(f"object {obj.name!r} has neither a shape nor a mesh")
    return check_mesh(mesh, f"mesh of object {obj.name!r}")
