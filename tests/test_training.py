from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.catalog import Contact, load_catalog, shipped_catalog
from tipforge.contact import TipShape
from tipforge.defaults import MIN_AREA_POINTS
from tipforge.errors import GeometryError
from tipforge.training import catalog_areas, contact_on_mesh, snap_to_surface


def test_training_catalog_gives_twelve_labelled_areas():
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)
    assert [a.area_id for a in areas] == list(range(12))
    assert sorted({a.label for a in areas}) == ["corner", "curved", "edge"]
    for a in areas:
        assert len(a.area.points) >= MIN_AREA_POINTS
        assert np.all(TipShape().contains(a.area.points))
        # both fingers of a grasp oppose each other (antipodal)
    for k in range(0, 12, 2):
        assert np.dot(areas[k].normal, areas[k + 1].normal) < -0.999


def test_snapped_normals_at_edge_and_corner():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    _, n_edge, _ = snap_to_surface(box, [0.02, 0.02, 0.0])
    assert np.allclose(n_edge, np.array([1, 1, 0]) / np.sqrt(2))
    _, n_corner, _ = snap_to_surface(box, [0.02, 0.02, 0.02])
    assert np.allclose(n_corner, np.ones(3) / np.sqrt(3))
    q, n_face, d = snap_to_surface(box, [0.0205, 0.003, 0.001])
    assert np.allclose(n_face, [1, 0, 0]) and np.isclose(d, 0.0005)
    assert np.allclose(q, [0.02, 0.003, 0.001])


def test_contact_far_from_surface_is_named():
    box = trimesh.creation.box(extents=[0.04, 0.04, 0.04])
    with pytest.raises(GeometryError, match=r"object 'x'.*5\.00 mm from the surface"):
        contact_on_mesh(box, Contact((0.025, 0, 0), (0, 0, 1), "flat"), "object 'x'")
