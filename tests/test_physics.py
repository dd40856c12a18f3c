"""The MuJoCo pull test (tipforge.physics) against the model's closed-form anchors, and the
model against it where both must agree."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tests.conftest import FLOW_RUN_ARGS
from tests.test_stability import BOX, BOX_GRASP, FLAT, TIP, groove
from tipforge import physics
from tipforge.physics_agreement import choice_check
from tipforge.stability import StabilityParams, grasp_from_arrays
from tipforge.stability import pull_test as model_pull

pytest.importorskip("mujoco")
pytestmark = pytest.mark.slow


def test_flat_pads_on_a_face_resist_two_mu_f_in_both_models():
    params = StabilityParams(mu=0.5)
    sim = physics.simulate_pull(BOX, BOX_GRASP, FLAT, FLAT, params, directions=("+X", "-Y"))
    model = model_pull(BOX, BOX_GRASP, FLAT, FLAT, params)
    for d in ("+X", "-Y"):
        assert sim.force[d] == pytest.approx(2 * params.mu * params.grip_force, rel=0.05)
        assert model.force[d] == pytest.approx(2 * params.mu * params.grip_force, rel=0.02)
    assert sim.equilibrium and sim.drift < 1e-4
    assert 0.05e-3 < sim.sink < 0.3e-3  # as deep as the model's Winkler layer, ~0.15 mm


def test_without_friction_neither_model_holds_in_plane():
    params = StabilityParams(mu=0.0)
    sim = physics.simulate_pull(BOX, BOX_GRASP, FLAT, FLAT, params, directions=("+X",))
    assert sim.force["+X"] < 0.05 * 2 * 0.5 * params.grip_force  # the ramp's resolution
    assert model_pull(BOX, BOX_GRASP, FLAT, FLAT, params).force["+X"] < 1e-3


def test_flat_pads_hold_two_f_along_the_closing_axis_in_both_models():
    """The stiffly coupled, force-controlled fingers: pulled along ±Z^F the far pad unloads at
    F - P/2, so both models hold 2F (the soft default coupling gave way at about 2 N)."""
    params = StabilityParams()
    sim = physics.simulate_pull(BOX, BOX_GRASP, FLAT, FLAT, params, directions=("+Z", "-Z"))
    model = model_pull(BOX, BOX_GRASP, FLAT, FLAT, params)
    for d in ("+Z", "-Z"):
        assert sim.force[d] == pytest.approx(2 * params.grip_force, rel=0.05)
        assert model.force[d] == pytest.approx(2 * params.grip_force, rel=0.05)


def test_a_grooved_pair_holds_a_cylinder_along_its_axis_in_both_models():
    """Two troughs on a cylinder pulled along its axis: 2 μ F / sin φ (φ at the tangent lines,
    tests/test_stability.py) within 10 % in both models."""
    from tests.test_stability import trough_tangent_slope

    cyl = trimesh.creation.cylinder(radius=0.010, height=0.12, sections=192)
    grasp = grasp_from_arrays([0.010, 0, 0], [-0.010, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 0, 1])
    tip = groove(1.0)
    params = StabilityParams()
    closed = 2 * params.mu * params.grip_force * np.sqrt(1 + trough_tangent_slope(tip, 0.01)**2)
    sim = physics.simulate_pull(cyl, grasp, tip, tip, params, directions=("+Y",)).force["+Y"]
    model = model_pull(cyl, grasp, tip, tip, params).force["+Y"]
    assert sim == pytest.approx(closed, rel=0.10)
    assert model == pytest.approx(closed, rel=0.10)
    flat_sim = physics.simulate_pull(cyl, grasp, FLAT, FLAT, params, directions=("+Y",)).force["+Y"]
    assert sim > 1.2 * flat_sim


def test_a_torque_about_the_grasp_axis_is_held_up_to_two_mu_f_r_bar_in_both_models():
    """Flat square pads under uniform pressure: 2 μ F r̄, r̄ = a (√2 + ln(1 + √2)) / 6, within
    15 %; MuJoCo's spheres have no torsional coefficient, its torque is friction at each
    contact's own distance from the axis."""
    from tipforge.stability import twist_test

    params = StabilityParams()
    closed = 2 * params.mu * params.grip_force * TIP.width * (
        np.sqrt(2) + np.log(1 + np.sqrt(2))) / 6
    assert physics.twist_test(BOX, BOX_GRASP, FLAT, FLAT, params) == pytest.approx(closed,
                                                                                   rel=0.15)
    assert twist_test(BOX, BOX_GRASP, FLAT, FLAT, params) == pytest.approx(closed, rel=0.15)


def test_a_curved_pad_on_a_flat_face_holds_what_flat_pads_do_in_both_models():
    """The discriminating case of the pressure law: a concave cap on a flat face is pressed
    along the face's normal, so it holds 2 μ F along the face (the earlier model, pressing
    along the pad's normal, said about 38 N; MuJoCo said 20)."""
    cap = _cap()
    params = StabilityParams()
    sim = physics.simulate_pull(BOX, BOX_GRASP, cap, cap, params, directions=("+X",)).force["+X"]
    model = model_pull(BOX, BOX_GRASP, cap, cap, params).force["+X"]
    for f in (sim, model):
        assert f == pytest.approx(2 * params.mu * params.grip_force, rel=0.06)


def test_an_object_grasped_off_its_centre_of_mass_turns_in_both_models():
    """A bar grasped 60 mm from its centre of mass and pulled across through it turns in the
    pads and breaks near 2 μ F r̄ / 60 mm in both models."""
    bar = trimesh.creation.box(extents=[0.04, 0.2, 0.04])
    grasp = grasp_from_arrays([0.02, 0.06, 0], [-0.02, 0.06, 0], [1, 0, 0], [-1, 0, 0],
                              [0, 0, 1])
    params = StabilityParams()
    limit = 2 * params.mu * params.grip_force * TIP.width * (
        np.sqrt(2) + np.log(1 + np.sqrt(2))) / 6 / 0.06
    sim = physics.simulate_pull(bar, grasp, FLAT, FLAT, params, directions=("+Y",)).force["+Y"]
    model = model_pull(bar, grasp, FLAT, FLAT, params)
    assert model.force["+Y"] == pytest.approx(limit, rel=0.15)
    assert sim == pytest.approx(limit, rel=0.25)
    assert model.turn_at_break["+Y"] > np.radians(1.0)


def _cap():
    from tipforge.catalog import load_catalog, shipped_catalog
    from tipforge.fingertip import design
    from tipforge.training import catalog_areas

    areas = catalog_areas(load_catalog(shipped_catalog("training")), TIP, 1e6, seed=0)
    return design([a.area.points for a in areas if a.object == "ball"], TIP)


def test_pad_spheres_have_their_tops_on_the_fingertip_surface():
    """Each sphere's point nearest the object (its top along the surface normal) lies on the
    Bézier surface, at the model's element centres."""
    from tipforge.pads import pad_elements

    tip = groove(1.0)
    radius = 0.003
    centres = physics.pad_spheres(tip, 10, radius)
    assert centres.shape == (100, 3)
    surface = pad_elements(tip.control.tobytes(), tip.control.shape, 10)
    assert np.allclose(np.linalg.norm(surface - centres, axis=1), radius)
    assert np.all(surface[:, 2] > centres[:, 2])  # below the surface, inside the pad
    box = physics.object_parts(BOX)
    assert len(box) == 1  # a convex object is its own hull, no decomposition
    ring = trimesh.creation.torus(major_radius=0.03, minor_radius=0.008, major_sections=32,
                                  minor_sections=12)
    parts = physics.object_parts(ring)
    assert len(parts) > 3  # CoACD splits the ring
    hull_volume = sum(trimesh.convex.convex_hull(p).volume for p in parts)
    assert hull_volume == pytest.approx(ring.volume, rel=0.35)


def test_the_physics_command_checks_a_run(pipeline_run, tmp_path):
    import shutil

    from typer.testing import CliRunner

    from cli import app
    from tipforge.app import runs, store

    run = tmp_path / pipeline_run.run_dir.name
    shutil.copytree(pipeline_run.run_dir, run)
    before = runs.read_manifest(run)
    result = CliRunner().invoke(app, ["physics", str(run), "--pair", "flat-flat"])
    assert result.exit_code == 0, result.output
    check = store.read_table(run, "physics_check").to_pandas()
    plans = store.read_table(run, "plans").to_pandas()
    ok = plans[(plans.pair == "flat-flat") & (plans.status == "ok")]
    assert len(check) == 4 * len(ok) and set(check.direction) == {"+X", "-X", "+Z", "-Z"}
    stab = store.read_table(run, "stability").to_pandas()
    merged = check.merge(stab, on=["object", "pair", "direction"])
    assert (merged.model_force == merged.break_force).all()  # the model's own figures
    assert (check.mujoco_force >= 0).all() and (check.seconds > 0).all()
    assert "designed beats flat, both models agree" in result.output
    after = runs.read_manifest(run)
    stage = after["stages"][-1]
    assert stage["stage"] == "physics" and stage["status"] == "completed"
    assert "benchmark" in stage["catalogs"] and stage["parameters"]["physics"]["elements"] == 10
    # an optional check keeps the run's own outcome (here: failed, by its broken scan)
    assert (after["status"], after["message"]) == (before["status"], before["message"])
    assert "Physics check" in (run / "report.html").read_text()
    bad = CliRunner().invoke(app, ["physics", str(run), "--pair", "X-Y"])
    assert bad.exit_code == 2 and "X-Y" in bad.output and "Traceback" not in bad.output


def test_a_run_with_the_physics_option_checks_its_plans(prefect_api, tmp_path):
    """`tipforge run --physics`: the pipeline evaluates, then simulates the flat pair and the
    designed pair of lowest median residual, and the report shows the agreement section."""
    from typer.testing import CliRunner

    from cli import app
    from tipforge.app import store

    cat = tmp_path / "one.yaml"
    cat.write_text("catalog: one\nobjects:\n  - name: block\n"
                   "    shape: {type: box, extents: [0.04, 0.05, 0.06]}\n")
    result = CliRunner().invoke(app, ["run", "--runs-root", str(tmp_path / "runs"),
                                      "--benchmark", str(cat), "--physics", "--iterations", "5",
                                      *FLOW_RUN_ARGS])
    assert result.exit_code == 0, result.output
    (run,) = (tmp_path / "runs").glob("run-*")
    check = store.read_table(run, "physics_check").to_pandas()
    assert set(check.direction) == {"+X", "-X", "+Z", "-Z"} and "flat-flat" in set(check.pair)
    assert "designed beats flat, both models agree" in result.output
    html = (run / "report.html").read_text()
    assert "Physics check" in html and "Break force per paper direction" in html


@pytest.mark.parametrize("angle", [0.0, 25.0])
def test_parallel_flat_pads_on_a_cylinders_chord_hold_the_flat_closed_forms_in_both_models(angle):
    """Fingers sliding along the closing axis, pads square to it: on a chord 0-25° off the
    cylinder's axis the plates meet it where its normal is the axis (no wedge): 2 μ F across
    the chord and 2 F along it (the model's side: tests/test_stability.py, 0-25°)."""
    from tests.test_stability import CYLINDER, chord

    params = StabilityParams()
    sim = physics.simulate_pull(CYLINDER, chord(angle), FLAT, FLAT, params,
                                directions=("+X", "-Y", "+Z"))
    assert sim.equilibrium and sim.drift < 1e-4
    for d in ("+X", "-Y"):
        assert sim.force[d] == pytest.approx(2 * params.mu * params.grip_force, rel=0.10)
    assert sim.force["+Z"] == pytest.approx(2 * params.grip_force, rel=0.05)


@pytest.mark.parametrize("tilt", [4.0, 8.0])
def test_a_box_on_a_tilted_line_turns_flush_and_holds_the_flat_closed_forms_in_mujoco(tilt):
    """The tilted box of tests/test_stability.py (μ = 0.1): MuJoCo turns it flush with the
    parallel pads and it holds 2 μ F along the faces and 2 F along the closing axis."""
    from tests.test_stability import TILT_MU, tilted_box_grasp

    params = StabilityParams(mu=TILT_MU)
    sim = physics.simulate_pull(BOX, tilted_box_grasp(tilt), FLAT, FLAT, params,
                                directions=("+X", "+Y", "+Z"))
    assert sim.equilibrium
    for d in ("+X", "+Y"):
        assert sim.force[d] == pytest.approx(2 * params.mu * params.grip_force, rel=0.10)
    assert sim.force["+Z"] == pytest.approx(2 * params.grip_force, rel=0.05)


def test_a_groove_on_a_chord_that_misses_the_cylinders_axis_centres_it_in_mujoco():
    """The groove pads on a chord 2 mm off the cylinder's axis (tests/test_stability.py):
    the cylinder shifts into the groove and holds 2 μ F / sin φ along its axis within 10 %."""
    from tests.test_stability import off_axis_groove

    cyl, off, tip, closed = off_axis_groove()
    params = StabilityParams()
    sim = physics.simulate_pull(cyl, off, tip, tip, params, directions=("+Y",))
    assert sim.equilibrium
    assert sim.force["+Y"] == pytest.approx(closed, rel=0.10)


def test_the_grasp_tipforge_plan_chooses_on_a_box_holds_the_closed_forms_in_mujoco():
    """Flat 20 × 30 mm pads on a 50 × 70 × 120 mm box with Baxter's gripper, planned by the
    public tipforge.plan (the choice by holding; the model's side is
    tests/test_grasp_planning.py) on the pipeline's odd grid of 9: MuJoCo holds 2 μ F along
    the faces and 2 F along the closing axis within the verdict's tie band, so the choice does
    not rest on the model. (On the default even grid of 16 the chord is 1.5° off the faces'
    normal: the model turns the box flush and holds 19.1 N, MuJoCo's friction keeps it on a
    pad's edge at 8.8 N; a disagreement of the two models, not of the choice.)"""
    import tipforge
    from tipforge.defaults import forces_tie
    from tipforge.fingertip import TipShape, flat
    from tipforge.planner import PlannerParams

    pad = flat(TipShape(width=0.02, length=0.03, depth=0.02))
    box = trimesh.creation.box(extents=[0.05, 0.07, 0.12])
    r = tipforge.plan(box, pad, pad, PlannerParams(iterations=9), rng=0)
    assert r.feasible and r.best.com_distance < 0.002
    params = StabilityParams()
    sim = physics.simulate_pull(box, r.best, pad, pad, params, directions=("+X", "-Y", "+Z"))
    assert sim.equilibrium
    for d in ("+X", "-Y"):
        assert forces_tie(sim.force[d], 2 * params.mu * params.grip_force), (d, sim.force)
    assert forces_tie(sim.force["+Z"], 2 * params.grip_force), sim.force


def test_choice_check_counts_where_mujoco_confirms_the_choice_by_holding():
    """choice_check on hand-made rows: the least over the directions both grasps were
    pulled in, capped at 30 N, ties within max(1 N, 10 %) count as confirmed, and the 80 %
    rule."""
    import pandas as pd

    def rows(obj, chosen, fit):
        out = []
        for grasp, forces in (("chosen", chosen), ("best fit", fit)):
            out += [{"object": obj, "pair": "I-I", "direction": d, "model_force": f,
                     "mujoco_force": f, "grasp": grasp}
                    for d, f in zip(("+X", "-X", "+Y"), forces, strict=True)]
        return out

    frame = pd.DataFrame(rows("a", (9.0, 12.0, 10.0), (5.0, 20.0, 20.0))  # 9 > 5
                         + rows("b", (4.0, 4.5, 4.2), (4.8, 5.0, 5.0))  # 4 vs 4.8: a tie
                         + rows("c", (31.0, 40.0, 35.0), (30.0, 30.0, 32.0))  # both capped
                         + rows("d", (2.0, 2.0, 2.0), (9.0, 9.0, 9.0)))  # MuJoCo disagrees
    out = choice_check(frame)
    assert out["plans"] == 4 and out["confirmed_plans"] == 3 and out["share"] == 0.75
    assert out["confirmed"] is False and [e["object"] for e in out["exceptions"]] == ["d"]
    assert choice_check(frame[frame.object != "d"])["confirmed"] is True
    assert choice_check(frame[frame.grasp == "chosen"])["plans"] == 0
