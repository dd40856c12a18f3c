from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from tipforge.catalog import CloudFile, load_catalog, shipped_catalog
from tipforge.errors import CatalogError, GeometryError
from tipforge.scans import ScanSpec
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
         r"exactly one of 'shape', 'mesh' or 'cloud', got 'shape' and 'mesh'"),
        (GOOD.replace("extents: [0.04, 0.04, 0.04]", "extents: [0.04, 1" + "0" * 400 + ", 1]"),
         r"shape\.extents\[1\]: expected a finite number"),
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


BOX = "shape: {type: box, extents: [0.04, 0.04, 0.04]}"


def write_cloud(path: Path, last: str = "0 0 1") -> Path:
    """A three-point ASCII PLY file (the catalog checks the path; tipforge.sampling reads the
    points, tests/test_sampling.py)."""
    path.write_text("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                    f"property float z\nend_header\n1 0 0\n0 1 0\n{last}\n")
    return path


def test_cloud_and_views_entries_load(tmp_path):
    (tmp_path / "scans").mkdir()
    write_cloud(tmp_path / "scans" / "part.ply")
    path = write(tmp_path, GOOD.replace(BOX, "cloud: {path: scans/part.ply, scale: 0.001}")
                 + GOOD.split("objects:\n")[1].replace("name: b", "name: seen").replace(
                     BOX, BOX + "\n    views: {count: 2, noise: 0.001, seed: 3, distance: 0.4, "
                     "elevation_deg: 20, fov_deg: 50}"))
    cat = load_catalog(path)
    cloud = cat["b"]
    assert cloud.cloud == CloudFile(path=(tmp_path / "scans" / "part.ply").resolve(),
                                   scale=0.001)
    assert cloud.shape is None and cloud.mesh is None and cloud.views is None
    seen = cat["seen"]
    assert seen.cloud is None and seen.shape is not None
    assert seen.views == ScanSpec(views=2, noise=0.001, seed=3, distance=0.4,
                                  elevation_deg=20, fov_deg=50)
    # only the count is required; the rest are ScanSpec's defaults
    minimal = load_catalog(write(tmp_path, GOOD.replace(BOX, BOX + "\n    views: {count: 1}"),
                                 "minimal.yaml"))
    assert minimal["b"].views == ScanSpec(views=1)
    # the digest covers the cloud file's bytes, not only the catalog's
    before = cat.digest
    write_cloud(tmp_path / "scans" / "part.ply", "0 0 2")
    assert load_catalog(path).digest != before


CLOUD = GOOD.replace(BOX, "cloud: {path: part.ply}")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (CLOUD.replace("part.ply", "part.xyz"),
         r"\('b'\)\.cloud\.path: expected a \.ply or \.pcd point cloud file, got 'part\.xyz'$"),
        (CLOUD.replace("    grasps:", "    mesh: {path: x.stl}\n    grasps:"),
         r"\('b'\): expected exactly one of 'shape', 'mesh' or 'cloud', got 'mesh' and 'cloud'"),
        (GOOD.replace(BOX, "description: nothing to see"),
         r"\('b'\): expected exactly one of 'shape', 'mesh' or 'cloud', got none"),
        (CLOUD.replace("    grasps:", "    views: {count: 2}\n    grasps:"),
         r"\('b'\)\.views: expected 'views' \(a simulated scan\) on a 'shape' or a 'mesh' "
         r"only"),
        (CLOUD.replace("{path: part.ply}", "{scale: 0.001}"),
         r"\('b'\)\.cloud: missing required key 'path'"),
        (CLOUD.replace("part.ply", "gone.ply"),
         r"\.cloud\.path: point cloud file 'gone\.ply' does not exist"),
        (CLOUD.replace("{path: part.ply}", "{path: part.ply, scale: 0}"),
         r"\.cloud\.scale: expected a number > 0, got 0"),
        (CLOUD.replace("{path: part.ply}", "{path: part.ply, colour: red}"),
         r"\.cloud: unknown key 'colour'"),
        (GOOD.replace(BOX, BOX + "\n    views: {count: 0}"),
         r"\.views: expected count to be an integer in 1\.\.8, got 0$"),
        (GOOD.replace(BOX, BOX + "\n    views: {count: 9}"),
         r"\.views: expected count to be an integer in 1\.\.8, got 9$"),
        (GOOD.replace(BOX, BOX + "\n    views: {count: 1.5}"),
         r"\.views: expected count to be an integer in 1\.\.8, got 1\.5$"),
        (GOOD.replace(BOX, BOX + "\n    views: {count: 2, noise: -1}"),
         r"\.views: expected noise ≥ 0 m, got -1$"),
        (GOOD.replace(BOX, BOX + "\n    views: {count: 2, noise: " + "x" * 500 + "}"),
         r"\.views\.noise: expected a number, got 'x+\.\.\.x+'$"),
        (GOOD.replace(BOX, BOX + "\n    views: {count: 2, zoom: 3}"),
         r"\.views: unknown key 'zoom' \(allowed: count, distance, elevation_deg, fov_deg, "
         r"noise, seed\)$"),
        (GOOD.replace(BOX, BOX + "\n    views: {noise: 0.001}"),
         r"\.views: missing required key 'count'$"),
        (GOOD.replace(BOX, BOX + "\n    views: 2"),
         r"\.views: expected a mapping, got int 2$"),
    ],
)
def test_bad_cloud_and_views_entries_name_the_key(tmp_path, text, message):
    write_cloud(tmp_path / "part.ply")
    (tmp_path / "x.stl").write_text("solid x\nendsolid x\n")
    path = write(tmp_path, text)
    with pytest.raises(CatalogError, match=message) as info:
        load_catalog(path)
    assert str(info.value).startswith(f"{path}: objects[0] ('b')")
    assert len(str(info.value).splitlines()) == 1


def test_a_cloud_link_is_judged_by_its_target(tmp_path):
    write_cloud(tmp_path / "points.xyz")
    (tmp_path / "part.ply").symlink_to(tmp_path / "points.xyz")
    with pytest.raises(CatalogError, match=r"got 'part\.ply' \(resolved to .*points\.xyz'\)"):
        load_catalog(write(tmp_path, CLOUD))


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
