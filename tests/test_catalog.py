from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.errors import CatalogError, GeometryError
from tipforge.shapes import build_mesh

from .conftest import SHARED_MESHES, needs_shared_meshes


def test_shipped_catalogs_load_and_build():
    training = load_catalog(shipped_catalog("training"))
    benchmark = load_catalog(shipped_catalog("benchmark"))
    assert len(training.objects) == 6
    assert sum(len(g.contacts) for o in training.objects for g in o.grasps) == 12
    assert {c.label for o in training.objects for g in o.grasps for c in g.contacts} >= {
        "edge", "corner", "curved"}
    assert len(benchmark.objects) >= 8
    assert not set(training.names) & set(benchmark.names)
    for obj in (*training.objects, *benchmark.objects):
        mesh = build_mesh(obj)
        assert mesh.is_watertight, obj.name
        assert mesh.volume > 0, obj.name
        # fits a parallel gripper of about 10 cm opening across its smallest extent
        assert min(mesh.extents) <= 0.1, obj.name


def write(tmp_path: Path, text: str, name: str = "cat.yaml") -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


GOOD = """
catalog: t
objects:
  - name: b
    shape: {type: box, extents: [0.04, 0.04, 0.04]}
    grasps:
      - name: g
        contacts:
          - {point: [0.02, 0, 0], pointing: [0, 0, 1], label: flat}
"""


def test_good_catalog_loads(tmp_path):
    cat = load_catalog(write(tmp_path, GOOD))
    assert cat.names == ("b",)
    assert cat["b"].grasps[0].contacts[0].label == "flat"
    assert len(cat.digest) == 64


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (GOOD.replace("label: flat", "label: flat, colour: red"), r"unknown key 'colour'"),
        (GOOD.replace("catalog: t", "catalog: t\nauthor: x"), r"top level: unknown key 'author'"),
        (GOOD.replace(", label: flat", ""), r"contacts\[0\]: missing required key 'label'"),
        (GOOD.replace("extents: [0.04, 0.04, 0.04]", "extents: [0.04, -0.04, 0.04]"),
         r"shape\.extents\[1\]: expected a number > 0, got -0\.04"),
        (GOOD.replace("extents: [0.04, 0.04, 0.04]", "radius: 0.04"),
         r"unknown key 'radius'"),
        (GOOD.replace("type: box", "type: blob"), r"unknown shape type 'blob'"),
        (GOOD.replace("label: flat", "label: bumpy"), r"unknown label 'bumpy'"),
        (GOOD.replace("pointing: [0, 0, 1]", "pointing: [0, 0, 0]"), "non-zero direction"),
        (GOOD.replace("shape: {type: box, extents: [0.04, 0.04, 0.04]}",
                      "mesh: {path: nothere.stl}"), r"mesh file 'nothere.stl' does not exist"),
        (GOOD.replace("shape: {type: box, extents: [0.04, 0.04, 0.04]}",
                      "mesh: {path: ../escape.stl}"), r"escapes the catalog folder"),
        (GOOD.replace("shape: {type: box, extents: [0.04, 0.04, 0.04]}",
                      "mesh: {path: /etc/passwd}"), r"absolute"),
        (GOOD.replace("    grasps:", "    mesh: {path: x.stl}\n    grasps:"),
         r"exactly one of 'shape' or 'mesh'"),
        (GOOD + GOOD.split("objects:\n")[1], r"'b' repeats"),
        ("catalog: t\nobjects: []\n", r"non-empty list of objects"),
        ("catalog: [unclosed\n", r"not valid YAML"),
    ],
)
def test_bad_catalogs_name_file_entry_and_key(tmp_path, text, message):
    path = write(tmp_path, text)
    (tmp_path.parent / "escape.stl").write_text("solid x\nendsolid x\n")
    with pytest.raises(CatalogError, match=message) as info:
        load_catalog(path)
    assert str(path) in str(info.value)


def test_missing_catalog_file(tmp_path):
    with pytest.raises(CatalogError, match="does not exist"):
        load_catalog(tmp_path / "none.yaml")


def test_unreadable_mesh_is_named(tmp_path):
    (tmp_path / "broken.stl").write_text("this is not a mesh")
    path = write(tmp_path, GOOD.replace("shape: {type: box, extents: [0.04, 0.04, 0.04]}",
                                        "mesh: {path: broken.stl}"))
    cat = load_catalog(path)
    with pytest.raises(GeometryError, match="object 'b'"):
        build_mesh(cat["b"])


@needs_shared_meshes
def test_shared_meshes_load_through_the_catalog_format(tmp_path):
    rows = [("sugar-box", "ycb/004_sugar_box.ply", 1.0), ("mug", "ycb/025_mug.ply", 1.0),
            ("featuretype", "other/featuretype_cad.stl", 0.0254),
            ("spot", "other/spot_cow.obj", 0.1)]
    text = "catalog: shared\nobjects:\n" + "".join(
        f"  - name: {n}\n    mesh: {{path: {p}, scale: {s}}}\n" for n, p, s in rows)
    # Paths that leave the catalog's folder are refused unless `root` widens the fence.
    nested = tmp_path / "a" / "b"
    nested.mkdir(parents=True)
    for entry in ("ycb", "other"):
        (tmp_path / "a" / entry).symlink_to(SHARED_MESHES / entry)
    path = nested / "s.yaml"
    path.write_text(text.replace("path: ", "path: ../"))
    with pytest.raises(CatalogError, match="escapes"):
        load_catalog(path)
    cat = load_catalog(path, root=SHARED_MESHES)
    for obj in cat.objects:
        mesh = build_mesh(obj)
        assert 0.02 < float(np.max(mesh.extents)) < 0.3, obj.name
