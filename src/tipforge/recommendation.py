"""Which fingertips to print and which pairs to mount (the paper's Section VI: only two
fingertips fit Baxter at a time, and one object found no good grasp with the pair chosen).

Given which pairs cover which objects (:mod:`tipforge.coverage`), two questions:

* *mounts*: with ``M`` pairs to swap between (every design printed), which pairs cover the
  most objects;
* *prints*: with ``N`` distinct designs printed (flat is free; a design serves every pair it
  is in, so III-III costs one design), which designs, and which pairs of them, cover the most.

Both budgets may also be given together. Among choices of equal coverage the one of most
*margin* wins: the sum over covered objects of log₂ of the best chosen pair's margin (least
break force over the load). Break force is what coverage is about, not the planner's residual;
the logarithm makes a doubling of any object's margin weigh the same, so one object held a
hundred times over cannot outweigh several held with modest room.

:func:`exact` solves each question as one integer program (scipy's ``milp``, HiGHS) whose
objective is the coverage plus the margin scaled so that all of it weighs less than one
object (lexicographic: a single program was 5-8× quicker than coverage then margin at that
coverage, measured on bench/recommend.py); :func:`brute_force` enumerates (the reference, for
small instances); :func:`greedy` is the usual baseline, printed beside the exact answer with
its gap.

Variables of the program, for pairs p, designs d and the (object o, pair p) that cover:
``x_p`` (pair chosen, binary), ``y_d`` (design printed, binary), ``z_op`` (o held by p, in
[0, 1]); ``Σ x ≤ M``, ``Σ y ≤ N``, ``x_p ≤ y_d`` for each design of p, ``z_op ≤ x_p``,
``Σ_p z_op ≤ 1``. For integral x the best z is integral (each object takes its best chosen
pair), so z need not be declared integer.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
import pandas as pd
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse import coo_matrix

from tipforge.checks import FloatArray
from tipforge.defaults import DEFAULT_MOUNTS, DEFAULT_PRINTS
from tipforge.errors import TipforgeError

T = TypeVar("T")

#: The fingertip every gripper has: never printed, free in every budget.
FLAT = "flat"

#: HiGHS's relative optimality gap: 1e-7 of an objective of at most a few thousand objects is
#: far below the half object that separates two coverages (:func:`margin_scale`); the margin,
#: weighed by ε, is then within 1e-7 × objective / ε log₂ units of the best (about 0.03 on
#: the 300-object benchmark, 6e-5 of its margin; HiGHS's default 1e-4 would allow 30).
MIP_GAP = 1e-7


class RecommendationError(TipforgeError):
    """Bad budgets of a recommendation."""


@dataclass(frozen=True)
class CoverProblem:
    """Which pair covers which object: ``margin`` (objects, pairs), the least break force over
    the load where the pair covers the object (≥ 1), NaN where it does not."""

    objects: tuple[str, ...]
    pairs: tuple[tuple[str, str], ...]
    margin: FloatArray

    def __post_init__(self) -> None:
        shape = (len(self.objects), len(self.pairs))
        if self.margin.shape != shape:
            raise ValueError(f"expected margin with shape {shape}, got {self.margin.shape}")
        held = self.margin[np.isfinite(self.margin)]
        if np.any(held < 1):
            raise ValueError("a covering margin is at least 1 (the load held)")

    @property
    def covers(self) -> np.ndarray:
        """(objects, pairs) bool."""
        return np.isfinite(self.margin)

    @property
    def designs(self) -> tuple[str, ...]:
        """The fingertips that must be printed for some pair, in order of appearance."""
        return tuple(dict.fromkeys(t for p in self.pairs for t in p if t != FLAT))

    def weight(self) -> FloatArray:
        """log₂ of the margin where covered, 0 elsewhere (objects, pairs)."""
        return np.where(self.covers, np.log2(np.where(self.covers, self.margin, 1.0)), 0.0)

    def pair_name(self, p: int) -> str:
        return "-".join(self.pairs[p])


def problem_from_coverage(frame: pd.DataFrame) -> CoverProblem:
    """A :class:`CoverProblem` from a coverage frame (:func:`tipforge.coverage.coverage`):
    objects and pairs sorted by name, so the integer program, and how it breaks a tie between
    equally good choices, follow from the coverage and not from the order of its rows (a
    run's tables list plans in the order they were merged)."""
    objects = tuple(sorted(set(frame.object)))
    pairs = tuple(sorted(set(zip(frame.tip_a, frame.tip_b, strict=True))))
    margin = np.full((len(objects), len(pairs)), np.nan)
    oi = {o: i for i, o in enumerate(objects)}
    pi = {p: j for j, p in enumerate(pairs)}
    for row in frame.to_dict("records"):
        if row["covered"]:
            margin[oi[row["object"]], pi[(row["tip_a"], row["tip_b"])]] = max(
                float(row["margin"]), 1.0)
    return CoverProblem(objects, pairs, margin)


@dataclass(frozen=True)
class Choice:
    """A chosen set of pairs: the designs they need printed, the objects covered (each by its
    best chosen pair, ``held_by``) and not, the margin objective, and for an exact answer
    whether the solver proved it optimal (None for greedy and brute force)."""

    pairs: tuple[str, ...]
    designs: tuple[str, ...]
    covered: tuple[str, ...]
    uncovered: tuple[str, ...]
    held_by: dict[str, str]
    margin: float
    optimal: bool | None = None


def check_budgets(designs: tuple[str, ...], mounts: int | None, prints: int | None) -> None:
    """One-line errors for budgets out of range: ``mounts`` from 1 to the number of pairs of
    the fingertips (``designs`` and flat: more mounts choose nothing more), ``prints`` from 0
    to the number of ``designs`` (the printable fingertips, flat not among them)."""
    for name, value, low in (("mounts", mounts, 1), ("prints", prints, 0)):
        if value is None:
            continue
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
            raise RecommendationError(f"recommend: expected {name} an integer ≥ {low}, got "
                                      f"{value!r}")
    tips = len(designs) + 1
    if mounts is not None and mounts > tips * (tips + 1) // 2:
        raise RecommendationError(
            f"recommend: expected mounts at most the {tips * (tips + 1) // 2} pairs of the "
            f"fingertips ({', '.join((*designs, 'flat'))}), got {mounts}")
    if prints is not None and prints > len(designs):
        raise RecommendationError(
            f"recommend: expected prints at most the {len(designs)} designs "
            f"({', '.join(designs) or 'none'}), got {prints}")


def choice_of(problem: CoverProblem, chosen: list[int], optimal: bool | None = None) -> Choice:
    """The :class:`Choice` of the pairs ``chosen`` (indices): each object held by its best
    chosen covering pair; pairs that hold no object are dropped (they add nothing)."""
    chosen = sorted(set(chosen))
    weight, covers = problem.weight(), problem.covers
    held_by: dict[str, str] = {}
    used: set[int] = set()
    margin = 0.0
    for i, obj in enumerate(problem.objects):
        options = [p for p in chosen if covers[i, p]]
        if not options:
            continue
        best = max(options, key=lambda p: (weight[i, p], -p))
        held_by[obj] = problem.pair_name(best)
        used.add(best)
        margin += float(weight[i, best])
    pairs = [p for p in chosen if p in used]
    return Choice(pairs=tuple(problem.pair_name(p) for p in pairs),
                  designs=tuple(d for d in problem.designs
                                if any(d in problem.pairs[p] for p in pairs)),
                  covered=tuple(o for o in problem.objects if o in held_by),
                  uncovered=tuple(o for o in problem.objects if o not in held_by),
                  held_by=held_by, margin=margin, optimal=optimal)


def _key(c: Choice) -> tuple[int, float]:
    return len(c.covered), round(c.margin, 9)


def _allowed(problem: CoverProblem, designs: set[str]) -> list[int]:
    return [p for p, pair in enumerate(problem.pairs)
            if all(t == FLAT or t in designs for t in pair)]


def brute_force(problem: CoverProblem, mounts: int | None = None,
                prints: int | None = None) -> Choice:
    """The best choice by enumeration: every set of at most ``mounts`` pairs (all pairs when
    None) among those whose designs fit ``prints``; exponential, the reference of
    :func:`exact` on small instances."""
    check_budgets(problem.designs, mounts, prints)
    design_sets = ([set(problem.designs)] if prints is None else
                   [set(s) for s in itertools.combinations(problem.designs, prints)])
    best: Choice | None = None
    for designs in design_sets:
        allowed = _allowed(problem, designs)
        size = len(allowed) if mounts is None else min(mounts, len(allowed))
        for chosen in itertools.combinations(allowed, size):
            c = choice_of(problem, list(chosen))
            if best is None or _key(c) > _key(best):
                best = c
    return best if best is not None else choice_of(problem, [])


def greedy(problem: CoverProblem, mounts: int | None = None,
           prints: int | None = None) -> Choice:
    """The greedy baseline. With ``prints`` and no ``mounts``: print one design at a time, the
    one that adds the most coverage (then margin) with every pair of the printed designs;
    otherwise add one pair at a time, the one that adds the most, keeping to ``prints``;
    stops when a step adds nothing."""
    check_budgets(problem.designs, mounts, prints)
    if prints is not None and mounts is None:
        return _greedy_prints(problem, prints)
    return _greedy_pairs(problem, len(problem.pairs) if mounts is None else mounts, prints)


def _best_step(current: Choice, options: list[tuple[Choice, T]]) -> tuple[Choice, T] | None:
    """The option (its choice, what it adds) that gains most over ``current``; None where
    none gains."""
    if not options:
        return None
    best = max(options, key=lambda s: _key(s[0]))
    return best if _key(best[0]) > _key(current) else None


def _greedy_prints(problem: CoverProblem, prints: int) -> Choice:
    printed: set[str] = set()
    current = choice_of(problem, _allowed(problem, printed))
    for _ in range(prints):
        step = _best_step(current, [(choice_of(problem, _allowed(problem, printed | {d})), d)
                                    for d in problem.designs if d not in printed])
        if step is None:
            break
        current = step[0]
        printed.add(step[1])
    return current


def _greedy_pairs(problem: CoverProblem, budget: int, prints: int | None) -> Choice:
    chosen: list[int] = []
    current = choice_of(problem, chosen)
    while len(chosen) < budget:
        options = [(choice_of(problem, [*chosen, p]), p) for p in range(len(problem.pairs))
                   if p not in chosen and (prints is None or len(
                       {t for q in [*chosen, p] for t in problem.pairs[q] if t != FLAT}) <= prints)]
        step = _best_step(current, options)
        if step is None:
            break
        current = step[0]
        chosen.append(step[1])
    return current


def exact(problem: CoverProblem, mounts: int | None = None, prints: int | None = None,
          margin: bool = True) -> Choice:
    """The best choice, by one integer program (module doc): the most objects covered, then
    (with ``margin``) the most margin at that coverage. ``optimal`` says whether HiGHS proved
    it optimal within ``MIP_GAP``: the coverage exactly, the margin to ``MIP_GAP`` × objective
    / ε log₂ units.
    Without ``margin`` the choice has the most coverage and the margin that choice happens to
    have (a curve of coverage against the budget needs no more)."""
    check_budgets(problem.designs, mounts, prints)
    program = _Program(problem, mounts, prints)
    if not program.z:
        return choice_of(problem, [], optimal=True)
    c = program.coverage_objective()
    if margin:
        c = c + margin_scale(problem) * program.margin_objective()
    result = program.solve(c)
    if result is None:
        raise RuntimeError("recommend: HiGHS found no solution of the program, which always "
                           "has one (nothing chosen)")
    x = result.x[:len(problem.pairs)]
    return choice_of(problem, [int(p) for p in np.flatnonzero(x > 0.5)],
                     optimal=result.status == 0)


def margin_scale(problem: CoverProblem) -> float:
    """ε of the objective ``coverage + ε margin``: every margin together weighs at most half
    an object, so no margin buys coverage, and within HiGHS's gap (``MIP_GAP``) the coverage
    is exact."""
    return 0.5 / (float(problem.weight().max(axis=1, initial=0.0).sum()) + 1.0)


class _Program:
    """The integer program of :func:`exact`: variables x (pairs), y (designs), z (covering
    (object, pair)), and its constraints; :meth:`solve` returns scipy's result (None when
    HiGHS found no solution)."""

    def __init__(self, problem: CoverProblem, mounts: int | None, prints: int | None) -> None:
        self.problem = problem
        n_p, designs = len(problem.pairs), problem.designs
        n_d = len(designs)
        self.z = [(int(o), int(p)) for o, p in zip(*np.nonzero(problem.covers), strict=True)]
        self.size = n_p + n_d + len(self.z)
        rows: list[tuple[list[int], list[float], float, float]] = []
        if mounts is not None:
            rows.append((list(range(n_p)), [1.0] * n_p, -math.inf, float(mounts)))
        if prints is not None:
            rows.append((list(range(n_p, n_p + n_d)), [1.0] * n_d, -math.inf, float(prints)))
        for p, pair in enumerate(problem.pairs):
            for d in {t for t in pair if t != FLAT}:
                rows.append(([p, n_p + designs.index(d)], [1.0, -1.0], -math.inf, 0.0))
        per_object: dict[int, list[int]] = {}
        for k, (o, p) in enumerate(self.z):
            rows.append(([n_p + n_d + k, p], [1.0, -1.0], -math.inf, 0.0))
            per_object.setdefault(o, []).append(n_p + n_d + k)
        for cols in per_object.values():
            rows.append((cols, [1.0] * len(cols), -math.inf, 1.0))
        self.rows = rows
        self.integrality = np.r_[np.ones(n_p + n_d), np.zeros(len(self.z))]

    def coverage_objective(self) -> FloatArray:
        c = np.zeros(self.size)
        c[self.size - len(self.z):] = -1.0
        return c

    def margin_objective(self) -> FloatArray:
        weight = self.problem.weight()
        c = np.zeros(self.size)
        c[self.size - len(self.z):] = [-weight[o, p] for o, p in self.z]
        return c

    def solve(self, c: FloatArray) -> Any:
        rows = self.rows
        r_idx = [i for i, (cols, _, _, _) in enumerate(rows) for _ in cols]
        c_idx = [col for cols, _, _, _ in rows for col in cols]
        vals = [v for _, vs, _, _ in rows for v in vs]
        a = coo_matrix((vals, (r_idx, c_idx)), shape=(len(rows), self.size)).tocsr()
        result = milp(c, constraints=LinearConstraint(a, [r[2] for r in rows],
                                                      [r[3] for r in rows]),
                      integrality=self.integrality, bounds=Bounds(0.0, 1.0),
                      options={"mip_rel_gap": MIP_GAP})
        return result if result.x is not None else None


@dataclass(frozen=True)
class Answer:
    """One question answered exactly and greedily: the budget, both choices."""

    question: str
    mounts: int | None
    prints: int | None
    exact: Choice
    greedy: Choice

    @property
    def gap(self) -> int:
        """Objects the exact answer covers beyond the greedy one (≥ 0)."""
        return len(self.exact.covered) - len(self.greedy.covered)


def answer(problem: CoverProblem, question: str, mounts: int | None = None,
           prints: int | None = None) -> Answer:
    """The exact and the greedy choice for the budgets."""
    return Answer(question, mounts, prints, exact(problem, mounts, prints),
                  greedy(problem, mounts, prints))


def curves(problem: CoverProblem) -> list[Answer]:
    """Coverage against the budget, exact (coverage only: ``exact(margin=False)``) and greedy:
    mounts from 1 until the exact answer covers every object some pair covers (more mounts
    cannot cover more), and prints from 0 to the number of designs."""
    coverable = int(problem.covers.any(axis=1).sum())
    out: list[Answer] = []
    for m in range(1, len(problem.pairs) + 1):
        out.append(Answer("mounts", m, None, exact(problem, mounts=m, margin=False),
                          greedy(problem, mounts=m)))
        if len(out[-1].exact.covered) == coverable:
            break
    for n in range(len(problem.designs) + 1):
        out.append(Answer("prints", None, n, exact(problem, prints=n, margin=False),
                          greedy(problem, prints=n)))
    return out


@dataclass(frozen=True)
class Recommendation:
    """The answers to the budgets asked (``asked``: mounts, then prints) and the coverage
    curve, over a coverage frame (:func:`tipforge.coverage.coverage`) under ``load_rule``."""

    problem: CoverProblem
    asked: tuple[Answer, ...]
    curve: tuple[Answer, ...]
    load_rule: str


def recommend(frame: pd.DataFrame, mounts: int = DEFAULT_MOUNTS, prints: int | None = None,
              load_rule: str = "") -> Recommendation:
    """The mounts question for ``mounts`` pairs and the prints question for ``prints``
    designs (default ``defaults.DEFAULT_PRINTS``, or every design where there are fewer),
    exact and greedy, and the coverage curve."""
    problem = problem_from_coverage(frame)
    if prints is None:
        prints = min(DEFAULT_PRINTS, len(problem.designs))
    check_budgets(problem.designs, mounts, prints)
    asked = (answer(problem, "mounts", mounts=mounts), answer(problem, "prints", prints=prints))
    return Recommendation(problem, asked, tuple(curves(problem)), load_rule)


def recommendation_rows(rec: Recommendation) -> list[dict[str, object]]:
    """``recommendation`` rows: each answer's exact and greedy choice."""
    rows: list[dict[str, object]] = []
    for asked, answers in ((True, rec.asked), (False, rec.curve)):
        for a in answers:
            for method, c in (("exact", a.exact), ("greedy", a.greedy)):
                rows.append({
                    "question": a.question, "mounts": a.mounts, "prints": a.prints,
                    "method": method, "asked": asked,
                    "objective": "coverage, then margin" if asked else "coverage",
                    "pairs": list(c.pairs),
                    "holds": [sum(1 for h in c.held_by.values() if h == p) for p in c.pairs],
                    "designs": list(c.designs),
                    "covered": len(c.covered), "objects": len(rec.problem.objects),
                    "uncovered": list(c.uncovered), "margin": c.margin,
                    "optimal": c.optimal if method == "exact" else None, "gap": a.gap,
                    "load_rule": rec.load_rule})
    return rows
