"""Planning on what a sensor saw (tipforge.perception) and judging it on the truth
(tipforge.truth)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tipforge.contact import TipShape, rms_mm
from tipforge.fingertip import flat
from tipforge.gripper import GripperSpec
from tipforge.perception import (
    OBSERVED_SPACINGS,
    carved_solid,
    free_margin,
    observed_contacts,
    perceive_cloud,
    perceive_scan,
)
from tipforge.planner import PlannerParams, plan
from tipforge.rays import RayScene
from tipforge.sampling import sample_surface
from tipforge.scans import ScanSpec, simulate_scan
from tipforge.truth import judge, true_contacts

from .geometry import body_holds_object

TIP = flat(TipShape())
REALISTIC = PlannerParams(iterations=9, levels=2, gripper=GripperSpec())
PAPER = PlannerParams.paper(iterations=8, levels=2)
MODES = pytest.mark.parametrize("params", [REALISTIC, PAPER], ids=["realistic", "paper"])


@pytest.fixture(scope="module")
def box():
    return trimesh.creation.box(extents=[0.04, 0.05, 0.06])


@pytest.fixture(scope="module")
def scans(box):
    return {v: perceive_scan(simulate_scan(box, ScanSpec(views=v)), box) for v in (1, 2)}


def test_the_carved_solid_holds_the_truth_and_leaves_what_the_cameras_saw_free(box, scans):
    for views, seen in scans.items():
        solid = seen.solid
        assert solid.is_watertight and solid.volume > box.volume, views
        rays = RayScene(solid)
        # every observed point is on the carved surface (sub-millimetre: marching cubes of the
        # signed range difference)
        assert np.median(rays.distance(seen.observed.cloud.points)) < 2e-4, views
        # the true box, 3 mm inside its faces (a cell and a bit: marching cubes rounds edges),
        # is all possibly occupied
        inside = sample_surface(box, 2e5, np.random.default_rng(0)).points * 0.9
        assert rays.inside(inside).all(), views
    # the ±y faces, which the two cameras see edge-on: 0.5 mm inside them is occupied (a
    # pixel's ray stands for its footprint: the nearest range of its neighbourhood counts)
    rays = RayScene(scans[2].solid)
    y_faces = np.array([[x, s * 0.0245, z] for x in np.linspace(-0.017, 0.017, 8)
                        for z in np.linspace(-0.027, 0.027, 8) for s in (-1, 1)])
    assert rays.inside(y_faces).all()
    # the space 1 cm in front of the +x face, which the first camera sees, is free
    front = np.array([[0.03, y, z] for y in (-0.02, 0.0, 0.02) for z in (-0.02, 0.0, 0.02)])
    scan = simulate_scan(box, ScanSpec(views=1))
    assert (free_margin(scan, front) > 0).all()
    assert not RayScene(carved_solid(scan)).inside(front).any()
    # the space behind the box from the only camera is hidden: possibly occupied
    behind = front * np.array([-1.0, 1.0, 1.0]) - np.array([0.01, 0.0, 0.0])
    assert (free_margin(scan, behind) <= 0).all()
    assert RayScene(carved_solid(scan)).inside(behind).all()


@MODES
def test_a_cloud_sampled_from_a_mesh_plans_the_grasp_the_mesh_plans(params):
    """A cylinder with flat fingertips: the end caps are its only flat faces, so both plans
    must take them; the cloud's grasp, judged on the true mesh, is within 0.05 mm RMS of the
    mesh's (flat on flat is 0) and its contacts are within 1 mm of the caps."""
    cyl = trimesh.creation.cylinder(radius=0.02, height=0.07, sections=96)
    seen = perceive_cloud(sample_surface(cyl, 1e6, np.random.default_rng(1)), cyl)
    on_mesh = plan(cyl, TIP, TIP, params, rng=0)
    on_cloud = plan(seen.solid, TIP, TIP, params, rng=0, observed=seen.observed)
    assert on_mesh.feasible and on_cloud.feasible
    for g in (on_mesh.best, on_cloud.best):
        assert abs(abs(g.c1[2]) - 0.035) < 1e-3 and abs(abs(g.c2[2]) - 0.035) < 1e-3
    judged = judge(cyl, on_cloud.best, TIP, TIP, params, rng=0)
    assert judged.touched and judged.shift < 1e-3
    assert abs(rms_mm(judged.cost, 2) - rms_mm(on_mesh.best.cost, 2)) < 0.05
    assert "Poisson surface" in on_cloud.note


def test_a_two_view_scan_of_a_box_plans_a_grasp_free_of_the_true_box(box, scans):
    seen = scans[2]
    result = plan(seen.solid, TIP, TIP, REALISTIC, rng=0, observed=seen.observed)
    assert result.feasible and result.best.collision_free
    g = result.best
    judged = judge(box, g, TIP, TIP, REALISTIC, rng=0)
    assert judged.touched and judged.collision_free and judged.shift < 1e-3
    # independently of the planner's distance queries: no body holds the true box
    spec = REALISTIC.gripper
    for body in spec.bodies(g):
        assert not body_holds_object(box, body, spec.tolerance)
    # the contacts are on the two faces the cameras saw (x = ±0.02)
    assert np.allclose(np.abs([g.c1[0], g.c2[0]]), 0.02, atol=1e-3)


@MODES
def test_a_one_view_scan_of_a_box_has_no_grasp_and_invents_no_contact(box, scans, params):
    seen = scans[1]
    result = plan(seen.solid, TIP, TIP, params, rng=0, observed=seen.observed)
    assert not result.feasible
    assert result.note.startswith("no grasp with both contacts on observed surface")
    assert "seen from 1 view" in result.note
    # every contact the search looked at is on observed points
    searched = np.concatenate(result.searched)
    if len(searched):
        dist, _ = seen.observed.tree.query(searched)
        assert dist.max() <= seen.observed.spacing


@MODES
def test_every_contact_of_a_scan_plan_lies_on_observed_points(scans, params):
    seen = scans[2]
    result = plan(seen.solid, TIP, TIP, params, rng=0, observed=seen.observed)
    assert result.feasible
    contacts = np.concatenate([*result.searched, *[[g.c1, g.c2] for g in result.top]])
    dist, _ = seen.observed.tree.query(contacts)
    assert dist.max() <= seen.observed.spacing
    assert seen.observed.spacing == pytest.approx(
        OBSERVED_SPACINGS * np.median(seen.observed.tree.query(
            seen.observed.cloud.points, k=2)[0][:, 1]))


def test_observed_contacts_move_along_their_line_onto_the_points(scans):
    seen = scans[2].observed
    d = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    # 0.5 mm off the +x face, on it, and 0.3 m away from anything
    points = np.array([[0.0205, 0.0, 0.0], [0.02, 0.01, 0.0], [0.3, 0.0, 0.0]])
    out = observed_contacts(seen, points, d)
    assert out.observed.tolist() == [True, True, False]
    assert np.allclose(out.points[:2, 0], 0.02, atol=1e-5)
    assert np.array_equal(out.points[2], points[2])


def test_judged_on_its_own_mesh_a_plan_keeps_its_contacts_and_verdict(box):
    result = plan(box, TIP, TIP, REALISTIC, rng=0)
    judged = judge(box, result.best, TIP, TIP, REALISTIC, rng=0)
    assert judged.touched and judged.shift < 1e-9
    assert judged.collision_free == result.best.collision_free
    assert judged.clearance == pytest.approx(result.best.clearance)
    # a grasp whose fingers close where nothing is meets nothing
    from dataclasses import replace

    up = np.array([0.0, 0.0, 0.2])
    away = replace(result.best, c1=result.best.c1 + up, c2=result.best.c2 + up)
    assert not true_contacts(RayScene(box), away)[0]
    assert not judge(box, away, TIP, TIP, REALISTIC).touched


def test_a_noisy_scan_carves_no_further_than_twice_its_noise_into_the_truth(box):
    """With 1 mm depth noise a ray's range may fall behind the surface; a point counts as free
    only 2σ in front of what a camera saw, so the true box, 1 mm inside its faces, is still
    all possibly occupied, while the space 1 cm in front of a seen face stays free."""
    scan = simulate_scan(box, ScanSpec(views=2, noise=0.001, seed=5))
    rays = RayScene(carved_solid(scan))
    half = np.asarray(box.extents) / 2
    points = sample_surface(box, 2e5, np.random.default_rng(1)).points
    # away from the edges, which marching cubes rounds by up to a cell (a carved level of 0
    # leaves 1.1 % of these outside)
    faces = np.sum(np.abs(points) > half - 0.003, axis=1) < 2
    assert rays.inside(points[faces] * (half - 0.001) / half).all()
    front = np.array([[0.03, y, z] for y in (-0.02, 0.0, 0.02) for z in (-0.02, 0.0, 0.02)])
    assert not rays.inside(front).any()
