"""Coverage (which pair holds which object) and the recommendation (which pairs to mount,
which designs to print): the integer program against brute force, greedy's known failures,
uncovered objects kept, bad budgets and loads refused."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
import trimesh

from tipforge import coverage, recommendation
from tipforge.catalog import CatalogObject
from tipforge.coverage import CoverageError, LoadRule
from tipforge.defaults import GRAVITY
from tipforge.errors import CatalogError
from tipforge.recommendation import (
    CoverProblem,
    RecommendationError,
    brute_force,
    exact,
    greedy,
)


def random_problem(rng: np.random.Generator, designs: int, objects: int,
                   density: float) -> CoverProblem:
    names = ["I", "II", "III", "IV", "V"][:designs]
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i:]] + [("flat", "flat")]
    margin = np.where(rng.random((objects, len(pairs))) < density,
                      1 + rng.exponential(2.0, (objects, len(pairs))), np.nan)
    return CoverProblem(tuple(f"o{i}" for i in range(objects)), tuple(pairs), margin)


def key(c: recommendation.Choice) -> tuple[int, float]:
    return len(c.covered), c.margin


@pytest.mark.parametrize("designs,objects,density", [(1, 4, 0.5), (2, 6, 0.3), (3, 8, 0.25),
                                                     (4, 10, 0.2), (3, 12, 0.4)])
def test_exact_equals_brute_force(designs, objects, density):
    rng = np.random.default_rng(1000 * designs + objects)
    for _ in range(6):
        problem = random_problem(rng, designs, objects, density)
        for mounts in (None, 1, 2, 3):
            for prints in (None, *range(designs + 1)):
                e = exact(problem, mounts, prints)
                b = brute_force(problem, mounts, prints)
                g = greedy(problem, mounts, prints)
                assert e.optimal
                assert len(e.covered) == len(b.covered)
                assert e.margin == pytest.approx(b.margin, rel=1e-4, abs=1e-9)
                assert key(g) <= (len(e.covered), e.margin + 1e-9)
                for c in (e, b, g):  # the budgets hold, and each object is counted once
                    assert mounts is None or len(c.pairs) <= mounts
                    assert prints is None or len(c.designs) <= prints
                    assert sorted(c.covered + c.uncovered) == sorted(problem.objects)
                    assert set(c.held_by.values()) <= set(c.pairs)


def test_margin_breaks_ties_of_coverage():
    # both pairs hold both objects; II-II holds them with more room
    problem = CoverProblem(("a", "b"), (("I", "I"), ("II", "II")),
                           np.array([[1.5, 4.0], [2.0, 8.0]]))
    c = exact(problem, mounts=1)
    assert c.pairs == ("II-II",)
    assert c.margin == pytest.approx(math.log2(4.0) + math.log2(8.0))


def test_greedy_mounts_can_be_strictly_worse():
    # A holds 1-4, B holds 1, 2, 5, C holds 3, 4, 6: greedy takes A first and then covers 5
    # of 6 with two mounts; B and C together hold all 6
    holds = {("A", "A"): {1, 2, 3, 4}, ("B", "B"): {1, 2, 5}, ("C", "C"): {3, 4, 6}}
    pairs = tuple(holds)
    margin = np.array([[2.0 if o in holds[p] else np.nan for p in pairs]
                       for o in range(1, 7)])
    problem = CoverProblem(tuple(f"o{o}" for o in range(1, 7)), pairs, margin)
    e, g = exact(problem, mounts=2), greedy(problem, mounts=2)
    assert len(g.covered) == 5 and len(e.covered) == 6
    assert set(e.pairs) == {"B-B", "C-C"}
    assert recommendation.answer(problem, "mounts", mounts=2).gap == 1


def test_greedy_prints_can_be_strictly_worse():
    # I-II holds four objects but neither I nor II alone holds anything; III-III holds three:
    # greedy prints III first and then nothing it adds helps, exact prints I and II
    pairs = (("I", "I"), ("I", "II"), ("II", "II"), ("III", "III"), ("flat", "flat"))
    margin = np.full((7, 5), np.nan)
    margin[:4, 1] = 3.0
    margin[4:, 3] = 3.0
    problem = CoverProblem(tuple(f"o{i}" for i in range(7)), pairs, margin)
    e, g = exact(problem, prints=2), greedy(problem, prints=2)
    assert len(e.covered) == 4 and set(e.designs) == {"I", "II"} and e.pairs == ("I-II",)
    assert len(g.covered) == 3 and "III" in g.designs


def test_an_object_no_pair_holds_is_reported_uncovered():
    margin = np.array([[2.0, np.nan], [np.nan, np.nan], [np.nan, 3.0]])
    problem = CoverProblem(("a", "never", "c"), (("I", "I"), ("flat", "flat")), margin)
    for c in (exact(problem), greedy(problem), brute_force(problem),
              exact(problem, mounts=1), exact(problem, prints=0)):
        assert "never" in c.uncovered and "never" not in c.held_by
    rows = recommendation.recommendation_rows(
        recommendation.Recommendation(problem, (recommendation.answer(problem, "mounts", 2),),
                                      tuple(recommendation.curves(problem)), "a fixed 1 N"))
    assert all("never" in r["uncovered"] for r in rows)
    assert all(r["objects"] == 3 for r in rows)


def test_prints_of_zero_leave_only_the_flat_pair():
    margin = np.array([[2.0, np.nan], [np.nan, 5.0]])
    problem = CoverProblem(("a", "b"), (("I", "I"), ("flat", "flat")), margin)
    c = exact(problem, prints=0)
    assert c.pairs == ("flat-flat",) and c.covered == ("b",) and c.designs == ()


@pytest.mark.parametrize("mounts,prints,message", [
    (0, None, "expected mounts an integer ≥ 1, got 0"),
    (-3, None, "expected mounts an integer ≥ 1, got -3"),
    (True, None, "expected mounts an integer ≥ 1, got True"),
    (None, -1, "expected prints an integer ≥ 0, got -1"),
    (None, 3, "expected prints at most the 2 designs (I, II), got 3"),
    (7, None, "expected mounts at most the 6 pairs of the fingertips (I, II, flat), got 7"),
    (10**12, None, "expected mounts at most the 6 pairs of the fingertips (I, II, flat), got "
                   "1000000000000"),
])
def test_bad_budgets_are_one_line(mounts, prints, message):
    with pytest.raises(RecommendationError) as err:
        recommendation.check_budgets(("I", "II"), mounts, prints)
    assert message in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("kwargs,message", [
    ({"load": 0.0}, "expected the load (N) a finite number > 0, got 0.0"),
    ({"load": -2}, "expected the load (N) a finite number > 0, got -2"),
    ({"load": float("nan")}, "expected the load (N) a finite number > 0, got nan"),
    ({"safety_factor": 0}, "expected the safety factor a finite number > 0, got 0"),
    ({"density": float("inf")}, "expected the density (kg/m³) a finite number > 0, got inf"),
])
def test_bad_loads_are_one_line(kwargs, message):
    with pytest.raises(CoverageError) as err:
        LoadRule(**kwargs)
    assert message in str(err.value)


# --- coverage --------------------------------------------------------------------------------

def plan(obj, pair, status="ok", collision_free=True):
    a, b = pair.split("-")
    return {"object": obj, "pair": pair, "tip_a": a, "tip_b": b, "status": status,
            "feasible": status == "ok", "message": "" if status == "ok" else "why",
            "collision_free": collision_free if status == "ok" else None}


def pulls(obj, pair, forces, equilibrium=True):
    return [{"object": obj, "pair": pair, "direction": d, "break_force": f,
             "equilibrium": equilibrium} for d, f in forces.items()]


FOUR = {"+X": 5.0, "-X": 6.0, "+Z": 7.0, "-Z": 8.0}
#: The six directions the recommendation holds the load in (the paper's four and ±Y^F).
SIX = {**FOUR, "+Y": 5.5, "-Y": 6.5}


def test_coverage_says_which_pair_holds_and_why_not():
    plans = pd.DataFrame([plan("o", "I-I"), plan("o", "I-II", status="infeasible"),
                          plan("o", "II-II", collision_free=False), plan("o", "flat-flat"),
                          plan("o", "III-III"), plan("o", "I-III", collision_free=None),
                          plan("o", "II-III")])
    stab = pd.DataFrame(
        pulls("o", "I-I", SIX) + pulls("o", "II-II", SIX)
        + pulls("o", "flat-flat", {**SIX, "+Z": 1.0})
        + pulls("o", "III-III", SIX, equilibrium=False)
        + pulls("o", "I-III", SIX)
        + pulls("o", "II-III", {**SIX, "-Y": 0.1}))  # gravity's pull in a top-down pick
    loads = {"o": coverage.ObjectLoad("o", 2.0, None, "fixed")}
    frame = coverage.coverage(plans, stab, loads).set_index("pair")
    assert frame.loc["I-I", "covered"] and frame.loc["I-I", "margin"] == pytest.approx(2.5)
    assert frame.loc["I-I", "least_break_n"] == 5.0
    assert frame.loc["I-II", "reason"] == "no grasp (infeasible: why)"
    assert frame.loc["II-II", "reason"] == "the gripper's bodies collide with the object"
    assert frame.loc["flat-flat", "reason"] == "breaks at 1.00 N < 2.00 N in +Z"
    assert frame.loc["III-III", "reason"] == "not held at rest (the stability model)"
    assert frame.loc["I-III", "covered"]  # the paper's planner checks no gripper bodies
    assert frame.loc["II-III", "reason"] == "breaks at 0.10 N < 2.00 N in -Y"
    assert list(frame.covered) == [r == "" for r in frame.reason]
    # the paper's four directions, asked by keyword, leave the pointing out
    paper = coverage.coverage(plans, stab, loads,
                              directions=("+X", "-X", "+Z", "-Z")).set_index("pair")
    assert paper.loc["II-III", "covered"] and paper.loc["II-III", "least_break_n"] == 5.0


def test_a_direction_without_a_pull_test_does_not_cover():
    plans = pd.DataFrame([plan("o", "I-I")])
    stab = pd.DataFrame(pulls("o", "I-I", {d: 9.0 for d in SIX if d != "-Z"}))
    frame = coverage.coverage(plans, stab, {"o": coverage.ObjectLoad("o", 1.0, None, "fixed")})
    assert not frame.covered.iloc[0] and frame.reason.iloc[0] == "no pull test in -Z"


def test_load_from_catalog_mass_closed_volume_and_open_scan():
    box = trimesh.creation.box(extents=(0.1, 0.05, 0.02))  # 1e-4 m³
    rule = LoadRule()
    weighed = CatalogObject("w", None, None, mass=0.3)
    assert coverage.object_load(weighed, rule).load == pytest.approx(0.3 * GRAVITY * 2)
    closed = coverage.object_load(CatalogObject("c", {"type": "box"}, None), rule, box)
    assert closed.source == "volume" and closed.mass == pytest.approx(0.1)
    assert closed.load == pytest.approx(0.1 * GRAVITY * 2)
    scan = box.copy()
    scan.update_faces(np.arange(len(scan.faces)) != 0)  # one triangle missing: open
    assert not scan.is_watertight
    opened = coverage.object_load(CatalogObject("s", {"type": "box"}, None), rule, scan)
    assert opened.source == "hull volume" and opened.mass == pytest.approx(0.1)
    fixed = coverage.object_load(weighed, LoadRule(load=4.0))
    assert (fixed.load, fixed.mass, fixed.source) == (4.0, None, "fixed")


def test_catalog_mass_is_checked(tmp_path):
    from tipforge.catalog import load_catalog

    body = ("catalog: c\nobjects:\n  - name: a\n    mass: {}\n"
            "    shape: {{type: box, extents: [0.02, 0.02, 0.02]}}\n")
    (tmp_path / "ok.yaml").write_text(body.format("0.25"))
    assert load_catalog(tmp_path / "ok.yaml")["a"].mass == 0.25
    for bad, says in (("-1", "expected a number > 0, got -1"),
                      ("heavy", "expected a number, got 'heavy'")):
        (tmp_path / "bad.yaml").write_text(body.format(bad))
        with pytest.raises(CatalogError, match=r"objects\[0\] \('a'\)\.mass: " + says):
            load_catalog(tmp_path / "bad.yaml")


def test_check_evaluated_names_an_object_without_plans():
    plans = pd.DataFrame([plan("o", "I-I")])
    objects = [CatalogObject("o", {}, None), CatalogObject("new", {}, None)]
    with pytest.raises(CoverageError, match="object 'new' has no plans in RUN"):
        coverage.check_evaluated(objects, plans, "RUN")


# --- the K sweep -----------------------------------------------------------------------------

@pytest.mark.parametrize("text,ks", [("2..6", [2, 3, 4, 5, 6]), ("3,2,5,3", [2, 3, 5]),
                                     (" 1 .. 2 ", [1, 2])])
def test_k_sweep_text(text, ks):
    from tipforge.app.sweep import parse_k_sweep

    assert parse_k_sweep(text) == ks


@pytest.mark.parametrize("text,says", [
    ("3..2", "low ≤ high"), ("0..3", "every K from 1 to 8"), ("2..9", "every K from 1 to 8"),
    ("4", "at least two K"), ("2-6", "a range such as 2..6"), ("", "a range such as 2..6"),
    ("2..x", "a range such as 2..6")])
def test_bad_k_sweeps_are_one_line(text, says):
    from tipforge.app.sweep import SweepError, parse_k_sweep

    with pytest.raises(SweepError) as err:
        parse_k_sweep(text)
    assert says in str(err.value) and "\n" not in str(err.value)


def test_the_sweep_verdict_is_most_held_then_fewest_prints_then_smallest_k():
    from tipforge.app.sweep import verdict

    def row(k, prints, covered):
        return {"k": k, "prints": prints, "covered": covered, "objects": 10,
                "designs": [f"d{i}" for i in range(prints)], "optimal": True}

    rows = [row(2, 0, 6), row(2, 1, 8), row(2, 2, 9),
            row(3, 0, 6), row(3, 1, 8), row(3, 2, 10), row(3, 3, 10),
            row(4, 0, 6), row(4, 1, 9), row(4, 2, 10), row(4, 3, 10), row(4, 4, 10)]
    v = verdict(rows)
    assert (v.k, v.prints, v.covered, v.designs) == (3, 2, 10, ("d0", "d1"))
    rows.append(row(5, 1, 10))  # a larger K that needs fewer prints wins
    assert (verdict(rows).k, verdict(rows).prints) == (5, 1)


def test_a_flat_scan_has_no_load_and_holds_nothing():
    sheet = trimesh.Trimesh(vertices=[[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0.05, 0.05, 0]],
                            faces=[[0, 1, 2], [1, 3, 2]])
    obj = CatalogObject("sheet", {"type": "box"}, None)
    with pytest.raises(CoverageError, match=r"encloses no volume .* give the object a mass"):
        coverage.object_load(obj, LoadRule(), sheet)
    no_load = coverage.ObjectLoad("sheet", None, None, "no load: flat")
    plans = pd.DataFrame([plan("sheet", "I-I")])
    frame = coverage.coverage(plans, pd.DataFrame(pulls("sheet", "I-I", SIX)),
                              {"sheet": no_load})
    assert not frame.covered.iloc[0]
    assert frame.reason.iloc[0] == "its load is unknown (see mass_source)"
    problem = recommendation.problem_from_coverage(frame)
    assert exact(problem).uncovered == ("sheet",)


def test_the_answer_depends_on_the_coverage_not_on_the_order_of_its_rows():
    """Ties (the coverage curve asks for the most objects only) are broken the same way
    whatever order the run's tables list the plans in."""
    rng = np.random.default_rng(7)
    for _ in range(8):
        problem = random_problem(rng, 3, 10, 0.45)
        rows = [{"object": o, "tip_a": a, "tip_b": b,
                 "covered": bool(np.isfinite(problem.margin[i, j])),
                 "margin": float(problem.margin[i, j]) if np.isfinite(problem.margin[i, j])
                 else float("nan")}
                for i, o in enumerate(problem.objects) for j, (a, b) in enumerate(problem.pairs)]
        frame = pd.DataFrame(rows)
        answers = set()
        for seed in range(4):
            shuffled = frame.sample(frac=1.0, random_state=seed).reset_index(drop=True)
            rec = recommendation.recommend(shuffled, mounts=2)
            answers.add(repr([(r["question"], r["method"], r["pairs"], r["covered"])
                              for r in recommendation.recommendation_rows(rec)]))
        assert len(answers) == 1
