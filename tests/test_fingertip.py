from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest

from tipforge import bezier
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.contact import TipShape, difference
from tipforge.fingertip import (
    BASIN_HOPS,
    SMOOTHING,
    FingertipError,
    design,
    flat,
    least_squares,
    refine,
    residuals,
)
from tipforge.printing import BaseSpec, PrintingError, export_3mf, export_stl, solid
from tipforge.synthetic import primitive_areas
from tipforge.training import catalog_areas

TIP = TipShape()
NEEDS_TOOLS = pytest.mark.skipif(
    not (shutil.which("admesh") and shutil.which("prusa-slicer")),
    reason="admesh and prusa-slicer are installed by `make test` (scripts/system-deps.sh)")


@pytest.fixture(scope="module")
def training():
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TIP, 1e6, seed=0)
    return {label: [a.area.points for a in areas if a.label == label]
            for label in ("corner", "edge", "curved")}


def grid_samples(control, count, rng, resolution=64):
    """Points of a known surface at parameters on the design's discretisation grid."""
    u, v = bezier.grid_parameters((resolution, resolution))
    pick = rng.choice(len(u), size=count, replace=False)
    return bezier.evaluate(control, u[pick], v[pick])


def test_recovers_a_known_surface(rng):
    truth = bezier.regular_control(TIP.width, TIP.length)
    truth[:, :, 2] = rng.uniform(-0.006, 0.006, (4, 4))
    areas = [grid_samples(truth, 400, rng) for _ in range(4)]
    d = design(areas, TIP)
    assert d.converged
    assert np.all(d.rms_mm < 1e-3)  # √γ below 1 µm for every area
    u, v = rng.random(5000), rng.random(5000)
    gap = np.abs(bezier.evaluate(d.control, u, v) - bezier.evaluate(truth, u, v))
    assert gap.max() < 1e-6  # within 1 µm over the whole fingertip


def test_flat_primitive_gives_flat_design(rng):
    areas = [np.column_stack([rng.uniform(-0.01, 0.01, (300, 2)), np.zeros(300)])
             for _ in range(3)]
    d = design(areas, TIP)
    assert np.abs(d.control[:, :, 2]).max() < 1e-9
    assert d.objective < 1e-18


def test_edge_gives_groove_and_sphere_gives_cap(training):
    edge = design(training["edge"], TIP)
    z = bezier.evaluate(edge.control, np.array([0.5, 0.5]), np.array([0.5, 0.0]))[:, 2]
    assert z[1] > z[0] + 0.005  # concave groove along y: higher at the side x = -w/2
    sphere = [a for a in training["curved"][:2]]
    cap = design(sphere, TIP)
    grid = bezier.discretise(cap.control, (9, 9)).reshape(9, 9, 3)
    centre, corners = grid[4, 4, 2], grid[[0, 0, 8, 8], [0, 8, 0, 8], 2]
    assert np.all(corners > centre + 0.002)  # concave cap rising to every corner
    assert cap.rms_mm.max() < 0.15


@pytest.mark.slow
def test_order_invariance_and_mirror_symmetry(training):
    areas = training["edge"]
    a = design(areas, TIP)
    b = design(areas[::-1], TIP)
    assert np.array_equal(a.control, b.control)
    assert np.array_equal(a.residuals, b.residuals[::-1])
    mirrored = [p * np.array([-1.0, 1.0, 1.0]) for p in areas]
    m = design(mirrored, TIP)
    assert np.allclose(m.control[:, ::-1, 2], a.control[:, :, 2], atol=2e-5)
    assert abs(m.objective - a.objective) <= 0.02 * a.objective


@pytest.mark.parametrize("label", ["corner", "edge", "curved"])
def test_never_worse_than_start_or_flat(training, label):
    d = design(training[label], TIP)
    base = flat(TIP, training[label])
    assert d.objective <= d.initial_objective
    assert d.objective <= base.objective
    assert np.allclose(d.residuals, residuals(d.control, training[label], TIP), rtol=1e-12)


@pytest.fixture(scope="module", params=[0.02, 0.03, 0.04], ids=["box20", "box30", "box40"])
def cube_corner(request):
    """Four cube corners seen along their diagonals (the pointing turned 0-75° about it), with
    boxes 20-40 mm deep: areas that cover only part of the footprint, where the unbounded
    least-squares fit runs to control heights far outside the box."""
    box = TipShape(depth=request.param)
    areas = primitive_areas("corner", 90.0, box)
    return box, areas, design(areas, box), least_squares(box, areas)


@pytest.mark.slow
def test_cube_corner_design_is_never_worse_than_the_bounded_fit(cube_corner):
    box, areas, d, fit = cube_corner
    assert d.converged
    assert d.objective <= fit.objective * (1 + 1e-12)
    assert d.lsq_objective == pytest.approx(fit.objective, rel=1e-12)
    assert d.objective < flat(box, areas).objective / 10
    assert np.allclose(d.residuals, residuals(d.control, areas, box), rtol=1e-12)
    half = box.depth / 2
    for c in (d.control, fit.control):  # both inside the box the areas came from
        assert np.abs(c[:, :, 2]).max() <= half * (1 + 1e-9)
    assert len(d.start_objectives) == len(d.start_names) == 4 + BASIN_HOPS
    assert d.start_names[:4] == ("least-squares", "smooth least-squares", "flat",
                                 "mean of own fits")
    assert d.objective == pytest.approx(min(d.start_objectives), rel=1e-3)  # the best is kept


def _unheld_at_bound(d, areas, box):
    """Control heights at a bound that eq. 10 does not hold there: moving one to the smooth
    continuation's height costs nothing (relative 1e-6), and that is not at the bound too."""
    fit = least_squares(box, areas, smoothing=SMOOTHING)
    half, base = box.depth / 2, residuals(d.control, areas, box).sum()
    out = []
    for i, j in zip(*np.nonzero(np.abs(d.control[:, :, 2]) >= half - 1e-9), strict=True):
        if np.isclose(fit.control[i, j, 2], d.control[i, j, 2], rtol=0, atol=1e-9):
            continue
        moved = d.control.copy()
        moved[i, j, 2] = fit.control[i, j, 2]
        if residuals(moved, areas, box).sum() <= base * (1 + 1e-6):
            out.append((i, j))
    return out


def test_no_control_height_sits_at_a_bound_that_nothing_holds(cube_corner):
    box, areas, d, _ = cube_corner
    assert _unheld_at_bound(d, areas, box) == []


def _random_primitive(seed):
    """2-5 areas sampled from one random smooth surface inside the box, each covering a random
    part of the footprint, with 0.05 mm noise."""
    rng = np.random.default_rng(seed)
    box = TipShape(depth=float(rng.choice([0.02, 0.03, 0.04])))
    truth = bezier.regular_control(box.width, box.length)
    truth[:, :, 2] = rng.uniform(-0.45, 0.45, (4, 4)) * box.depth
    areas = []
    for _ in range(int(rng.integers(2, 6))):
        lo, span = rng.uniform(0, 0.5, 2), rng.uniform(0.3, 0.5, 2)
        u, v = (lo[0] + span[0] * rng.random(300), lo[1] + span[1] * rng.random(300))
        p = bezier.evaluate(truth, u, v)
        p[:, 2] += rng.normal(scale=5e-5, size=len(p))
        areas.append(p)
    return box, areas


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(4))
def test_random_primitives_never_worse_than_either_baseline(seed):
    box, areas = _random_primitive(seed)
    d = design(areas, box)
    fit = least_squares(box, areas)
    assert d.objective <= fit.objective * (1 + 1e-12)
    assert d.objective <= flat(box, areas).objective
    assert _unheld_at_bound(d, areas, box) == []
    if seed < 2:  # the same design whatever order the areas come in
        again = design(areas[::-1], box)
        assert np.array_equal(again.control, d.control)
        assert np.array_equal(again.residuals, d.residuals[::-1])


def test_a_bilinear_fingertip_designs_too(training):
    d = design(training["curved"], TIP, degree=(1, 1))
    assert d.control.shape == (2, 2, 3) and d.objective <= d.lsq_objective


def test_refine_never_worse_than_its_start(rng):
    box, areas = _random_primitive(7)
    start = bezier.regular_control(box.width, box.length)
    start[:, :, 2] = rng.uniform(-0.5, 0.5, (4, 4)) * box.depth
    r = refine(areas, box, start)
    assert r.objective <= residuals(start, areas, box).sum()
    assert np.allclose(r.residuals, residuals(r.control, areas, box), rtol=1e-12)
    with pytest.raises(FingertipError, match="regular x-y grid"):
        refine(areas, box, start + 1e-3)


def test_least_squares_fit_recovers_a_covered_surface(rng):
    truth = bezier.regular_control(TIP.width, TIP.length)
    truth[:, :, 2] = rng.uniform(-0.006, 0.006, (4, 4))
    u, v = rng.random(3000), rng.random(3000)
    areas = [bezier.evaluate(truth, u[k::3], v[k::3]) for k in range(3)]
    fit = least_squares(TIP, areas)
    # the tie-break moves a fully covered surface by nanometres; the smooth fit by millimetres
    smooth = least_squares(TIP, areas, smoothing=SMOOTHING)
    assert np.abs(smooth.control[:, :, 2] - truth[:, :, 2]).max() > 1e-4
    assert np.abs(fit.control[:, :, 2] - truth[:, :, 2]).max() < 1e-8
    assert fit.status == "bounded least-squares fit"


def test_residual_is_eq3_against_the_discretised_surface(training):
    d = design(training["curved"], TIP)
    surf = bezier.discretise(d.control, (64, 64))
    for area, r in zip(training["curved"], d.residuals, strict=True):
        assert np.isclose(difference(area, surf), r, rtol=1e-9)


def test_flat_baseline():
    f = flat(TIP)
    assert np.all(f.control[:, :, 2] == 0) and len(f.residuals) == 0
    assert np.allclose(bezier.boundary_residual(f.control, TIP.width, TIP.length), 0)


@pytest.mark.parametrize(("areas", "message"), [
    ([], "at least one contact area"),
    ([np.zeros((5, 3))], "fewer than the minimum 32"),
    ([np.full((100, 3), 0.05)], "not in a contact frame"),
    ([np.zeros((100, 2))], r"shape \(n, 3\)"),
])
def test_bad_input(areas, message):
    with pytest.raises(FingertipError if "shape" not in message else ValueError, match=message):
        design(areas, TIP)


def test_unconverged_design_is_reported(training):
    with pytest.raises(FingertipError, match="did not converge"):
        design(training["corner"], TIP, max_iter=1)
    d = design(training["corner"], TIP, max_iter=1, strict=False)
    assert not d.converged and "SLSQP" in d.status


def test_solid_is_closed_and_its_top_is_the_design(training, rng):
    d = design(training["edge"], TIP)
    m = solid(d)
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    assert not m.split(only_watertight=False)[1:]  # one body
    tops = m.vertices[m.vertices[:, 2] > m.bounds[0, 2] + BaseSpec().base_thickness + 1e-4]
    u = (tops[:, 1] + TIP.length / 2) / TIP.length
    v = (tops[:, 0] + TIP.width / 2) / TIP.width
    on_surface = tops[:, 2] - bezier.evaluate(d.control, u, v)[:, 2]
    assert np.abs(on_surface).max() < 1e-8  # manifold3d's vertex merge: nanometres
    # faces of the top: their sampled points are within printing tolerance (10 µm) of the design
    pts, face = m.sample(4000, return_index=True, seed=1)
    up = m.face_normals[face][:, 2] > 0.2
    pts = pts[up & (pts[:, 2] > m.bounds[0, 2] + BaseSpec().base_thickness + 1e-4)]
    u = (pts[:, 1] + TIP.length / 2) / TIP.length
    v = (pts[:, 0] + TIP.width / 2) / TIP.width
    assert np.abs(pts[:, 2] - bezier.evaluate(d.control, u, v)[:, 2]).max() < 1e-5


def test_bad_base():
    with pytest.raises(PrintingError, match="shallower"):
        BaseSpec(slot_depth=0.01)
    with pytest.raises(PrintingError, match="pad_thickness"):
        BaseSpec(pad_thickness=-1)


@pytest.mark.slow
@NEEDS_TOOLS
def test_exported_files_pass_admesh_and_slice(training, tmp_path):
    d = design(training["corner"], TIP)
    m = solid(d)
    stl = export_stl(m, tmp_path / "corner.stl")
    three = export_3mf(m, tmp_path / "corner.3mf")
    report = subprocess.run(["admesh", str(stl)], capture_output=True, text=True,
                            check=True).stdout
    for key in ("Degenerate facets", "Total disconnected facets", "Backwards edges",
                "Edges fixed", "Facets added"):
        assert re.search(rf"{key}\s*:\s*0\b", report), (key, report)
    assert re.search(r"Number of parts\s*:\s*1\b", report)
    volume_mm3 = float(re.search(r"Volume\s*:\s*([\d.]+)", report).group(1))
    assert np.isclose(volume_mm3, m.volume * 1e9, rtol=1e-4)  # millimetres
    with zipfile.ZipFile(three) as z:
        model = ElementTree.fromstring(z.read("3D/3dmodel.model"))
    assert model.get("unit") == "millimeter"
    height = (m.bounds[1, 2] - m.bounds[0, 2]) * 1e3
    for path in (stl, three):
        gcode = tmp_path / f"{path.stem}{path.suffix}.gcode"
        subprocess.run(["prusa-slicer", "--export-gcode", str(path), "--output", str(gcode)],
                       capture_output=True, text=True, check=True, timeout=120)
        text = gcode.read_text()
        layer = float(re.search(r"^; layer_height = ([\d.]+)", text, re.M).group(1))
        first = float(re.search(r"^; first_layer_height = ([\d.]+)", text, re.M).group(1))
        expected = 1 + (height - first) / layer
        assert abs(text.count(";LAYER_CHANGE") - expected) <= 1.5, (path, expected)


@pytest.mark.slow
def test_more_hops_are_never_worse_and_the_same_seed_gives_the_same_design():
    """The design's search budget is a count of basin hops: hop k draws the same perturbation
    whatever the count and the best is kept, so more hops never give a worse design; the same
    seed and count give the same design; a count that is not one is refused."""
    tip = TipShape()
    areas = primitive_areas("corner", 60.0, tip, angles=(0.0, 40.0))  # sharp: many basins
    few = design(areas, tip, hops=1, rng=3)
    many = design(areas, tip, hops=3, rng=3)
    assert many.objective <= few.objective
    again = design(areas, tip, hops=3, rng=3)
    assert np.array_equal(again.control, many.control)
    assert len(many.start_names) == len(few.start_names) + 2
    for bad in (-1, 1.5, True):
        with pytest.raises(FingertipError, match="hops"):
            design(areas, tip, hops=bad)
