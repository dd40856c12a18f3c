"""Geometric matching (Section V-3, eq. 12): scoring a level's grasp candidates against the two
fingertips and choosing the best one the gripper can execute.

A candidate's cost is ``min(γ(τa, C1) + γ(τb, C2), γ(τa, C2) + γ(τb, C1))`` (the finger swap);
its objective adds a per-pair ``penalty`` (the planner's centre-of-mass term, zero in the paper's
mode). The level's best is the candidate of least objective (ties: the first in Algorithm 2's
(α, β, t) order) among those a ``free`` test accepts (the gripper's collision check; every
candidate without a gripper). Three methods give it:

- :func:`score_reference`: Algorithm 2 as written, :func:`tipforge.contact.extract_area` and
  :func:`tipforge.contact.difference` per candidate, every candidate tested;
- :func:`score_exact`: the same candidates extracted at once (:mod:`tipforge.candidate_areas`),
  pruned exactly (a candidate whose lower bound, from a subset of its points, cannot beat the
  best accepted one is skipped) and tested lazily in objective order; the same best;
- :func:`score_screened`: every candidate ranked by a screening γ (the nearest target point's z
  from a voxel table, :class:`tipforge.contact.HeightTable`), the best ranked re-scored by
  eq. 3 exactly; its best can differ from the others' only when the screen ranks the true best
  behind every re-scored candidate (``bench/planner.py`` measures it), and its cost is always
  the exact γ of the grasp it returns.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, partial

import numpy as np
from scipy.spatial import cKDTree

from tipforge.candidate_areas import CandidateAreas, ScreenTables, extract_areas
from tipforge.candidates import Level
from tipforge.checks import FloatArray
from tipforge.contact import DifferenceTarget, HeightTable, TipShape, difference, extract_area
from tipforge.errors import ContactAreaError, GeometryError
from tipforge.sampling import PointCloud

#: A test of scored candidates by index (k = p·T + q) and finger swap (tip a on c2): True where
#: the gripper can execute them.
FreeTest = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Fingertip:
    """A fingertip as the planner compares contact areas with it: its discretised surface for
    eq. 3, and the screening table of its nearest heights (None for a flat tip, whose eq. 3 needs
    no nearest-neighbour search at all)."""

    target: DifferenceTarget
    table: HeightTable | None


@dataclass(frozen=True)
class Matching:
    """What scoring needs: the object's cloud and KD-tree, the pad's box, the two tips."""

    cloud: PointCloud
    tree: cKDTree
    tip: TipShape
    tips: tuple[Fingertip, Fingertip]
    min_points: int

    @property
    def same_tips(self) -> bool:
        return bool(np.array_equal(self.tips[0].target.points, self.tips[1].target.points))

    @cached_property
    def screen(self) -> ScreenTables | Callable[..., list[FloatArray]]:
        """The screening correspondence of the tips scored (one when both are the same): as
        tables for the compiled sweep where their voxels agree, else :func:`screening_z`."""
        tips = self.tips[:1] if self.same_tips else self.tips
        tables = [t.table for t in tips if t.table is not None]
        if all(tables[0].same_grid(t) for t in tables[1:]):
            shape = tuple(tables[0].heights.shape) if tables else (1, 1, 1)
            return ScreenTables(
                levels=np.array([t.target.level if t.table is None else 0.0 for t in tips]),
                flat=np.array([t.table is None for t in tips]),
                heights=np.stack([np.zeros(shape) if t.table is None else t.table.heights
                                  for t in tips]),
                half=tables[0].half if tables else np.ones(3),
                voxel=float(tables[0].voxel) if tables else 1.0)
        return partial(screening_z, tips)


@dataclass(frozen=True)
class Scores:
    """The candidates of a level scored exactly.

    Attributes
    ----------
    index : (n,) int — candidate k = p·T + q, ascending
    parts : (n, 4) float — γ(a, C1), γ(b, C2), γ(a, C2), γ(b, C1)
    objective : (n,) float — cost plus the pair's penalty
    best : int | None — position (into ``index``) of the level's best accepted candidate
    """

    index: np.ndarray
    parts: FloatArray
    objective: FloatArray
    best: int | None

    @property
    def cost(self) -> FloatArray:
        return costs(self.parts)


def costs(parts: FloatArray) -> FloatArray:
    """(n,) float: eq. 12 with the finger swap, from (n, 4) parts."""
    return np.minimum(parts[:, 0] + parts[:, 1], parts[:, 2] + parts[:, 3])


def _all_free(index: np.ndarray, swapped: np.ndarray) -> np.ndarray:
    return np.ones(len(index), dtype=bool)


def _swapped(parts: FloatArray) -> np.ndarray:
    """(n,) bool: tip a is on c2 (the swapped assignment is strictly cheaper)."""
    return np.asarray(parts[:, 2] + parts[:, 3] < parts[:, 0] + parts[:, 1])


#: Candidates tested together by the free test while looking for the best accepted one.
FREE_BATCH = 8


class _Best:
    """The best accepted candidate among those scored so far, found by testing candidates in
    (objective, index) order only while they could still improve it."""

    def __init__(self, free: FreeTest, bound: float) -> None:
        self.free, self.value, self.k = free, float(bound), -1
        self.tested: dict[int, bool] = {}

    def offer(self, index: np.ndarray, objective: FloatArray, swapped: np.ndarray) -> None:
        """Consider newly scored candidates."""
        order = np.lexsort((index, objective))
        order = order[objective[order] < self.value]
        for start in range(0, len(order), FREE_BATCH):
            chunk = order[start:start + FREE_BATCH]
            chunk = chunk[objective[chunk] < self.value]
            if not len(chunk):
                return
            new = np.array([c for c in chunk if int(index[c]) not in self.tested], dtype=np.int64)
            if len(new):
                for k, ok in zip(index[new], self.free(index[new], swapped[new]), strict=True):
                    self.tested[int(k)] = bool(ok)
            for c in chunk:
                if self.tested[int(index[c])]:
                    self.value, self.k = float(objective[c]), int(index[c])
                    return


def _finish(index: list[int], parts: list[FloatArray], penalty: FloatArray, t: int,
            best: _Best) -> Scores:
    """The scored candidates in index order, and where the best accepted one is."""
    if not index:
        return Scores(index=np.zeros(0, dtype=np.int64), parts=np.zeros((0, 4)),
                      objective=np.zeros(0), best=None)
    idx = np.asarray(index, dtype=np.int64)
    prt = np.concatenate(parts)
    order = np.argsort(idx, kind="stable")
    idx, prt = idx[order], prt[order]
    objective = costs(prt) + penalty[idx // t]
    pos = int(np.searchsorted(idx, best.k)) if best.k >= 0 else None
    return Scores(index=idx, parts=prt, objective=objective, best=pos)


def score_reference(m: Matching, level: Level, penalty: FloatArray, free: FreeTest | None,
                    bound: float, counts: dict[str, int]) -> Scores:
    """Algorithm 2's inner loops as written: extract_area and difference per candidate, then
    the free test on every candidate."""
    pts, nrm = m.cloud.points, m.cloud.normals
    ta, tb = m.tips[0].target.points, m.tips[1].target.points
    pairs, t = level.pairs, len(level.ts)
    index: list[int] = []
    parts: list[tuple[float, float, float, float]] = []
    for i in range(len(pairs)):
        for q in range(t):
            counts["evaluated"] += 1
            pointing = level.pointing[i, q]
            axis = pairs.c1[i] - pairs.c2[i]  # each pad faces along the closing axis
            try:
                a1 = extract_area(pts, nrm, pairs.c1[i], axis, pointing, m.tip,
                                  min_points=m.min_points)
                a2 = extract_area(pts, nrm, pairs.c2[i], -axis, pointing, m.tip,
                                  min_points=m.min_points)
            except ContactAreaError:
                continue
            except GeometryError:  # pointing parallel to the closing axis
                continue
            counts["scored"] += 1
            parts.append((difference(ta, a1), difference(tb, a2), difference(ta, a2),
                          difference(tb, a1)))
            index.append(i * t + q)
    best = _Best(free or _all_free, bound)
    if index:
        idx = np.asarray(index, dtype=np.int64)
        got = np.asarray(parts, dtype=np.float64)
        ok = (free or _all_free)(idx, _swapped(got))
        best.tested = {int(k): bool(o) for k, o in zip(idx, ok, strict=True)}
        counts["rejected"] += int((~ok).sum())
        best.offer(idx, costs(got) + penalty[idx // t], _swapped(got))
    return _finish(index, [np.asarray(parts, dtype=np.float64).reshape(-1, 4)], penalty, t,
                   best)


@dataclass(frozen=True)
class _Scored:
    """A level's candidates with enough points (index k ascending) and their areas' sizes."""

    index: np.ndarray
    n1: FloatArray
    n2: FloatArray


def _scored(areas: CandidateAreas, min_points: int, counts: dict[str, int]) -> _Scored:
    c1, c2 = areas.counts[0::2], areas.counts[1::2]
    ok = ((c1 >= min_points) & (c2 >= min_points)
          & areas.frames.valid[0::2] & areas.frames.valid[1::2])
    counts["evaluated"] += ok.size
    index = np.flatnonzero(ok.reshape(-1))
    counts["scored"] += len(index)
    return _Scored(index=index, n1=c1.reshape(-1)[index].astype(np.float64),
                   n2=c2.reshape(-1)[index].astype(np.float64))


def _areas_of(areas: CandidateAreas, index: np.ndarray, t: int
              ) -> tuple[list[FloatArray], list[FloatArray]]:
    return ([areas.area(2 * int(k // t), int(k % t)) for k in index],
            [areas.area(2 * int(k // t) + 1, int(k % t)) for k in index])


def _gammas(m: Matching, a1: list[FloatArray], a2: list[FloatArray]) -> FloatArray:
    """(n, 4) float: eq. 3's γ(a, C1), γ(b, C2), γ(a, C2), γ(b, C1)."""
    ta, tb = m.tips[0].target, m.tips[1].target
    ga1, ga2 = ta.gammas(a1), ta.gammas(a2)
    gb1 = ga1 if m.same_tips else tb.gammas(a1)
    gb2 = ga2 if m.same_tips else tb.gammas(a2)
    return np.column_stack([ga1, gb2, ga2, gb1])


def screening_z(tips: tuple[Fingertip, ...], x: FloatArray, y: FloatArray, z: FloatArray
                ) -> list[FloatArray]:
    """The screening z of each tip at frame points ``(x, y, z)``: its height table, or eq. 3's
    exact z for a flat tip; tables on the same voxels share one index computation."""
    tables = [t.table for t in tips]
    index = None
    if all(t is not None for t in tables) and all(
            tables[0].same_grid(t) for t in tables[1:]):  # type: ignore[union-attr,arg-type]
        index = tables[0].flat_index(x, y, z)  # type: ignore[union-attr]
    out = []
    for tip in tips:
        if tip.table is None:
            out.append(tip.target._nearest_z(np.column_stack([x, y, z])))
        elif index is not None:
            out.append(np.asarray(tip.table.heights.reshape(-1)[index]))
        else:
            out.append(tip.table.nearest_z(np.column_stack([x, y, z])))
    return out


#: The screen re-scores exactly at least RERANK_MIN of its best-ranked accepted candidates, then
#: every further one whose screening objective is within RERANK_SLACK of the best exact one, up
#: to RERANK_MAX (unless none was accepted yet). Measured (contact.SCREEN_VOXEL): the screening
#: γ is within 0.2-2.7 % of eq. 3's at the median, 1.0-4.9 % at worst near the best, and ranks
#: the exact best at most 6th.
RERANK_MIN = 32
RERANK_SLACK = 0.02
RERANK_MAX = 128


def screen_objectives(m: Matching, areas: CandidateAreas, scored: _Scored, level: Level,
                      penalty: FloatArray) -> FloatArray:
    """The screening objective of every scored candidate, from the sums that
    :func:`extract_areas` accumulated with :func:`screening_z`."""
    t = len(level.ts)
    sa = areas.screen[0].reshape(len(level.pairs), 2, t)
    sb = areas.screen[-1].reshape(len(level.pairs), 2, t)
    p, q = scored.index // t, scored.index % t
    return np.minimum(sa[p, 0, q] / scored.n1 + sb[p, 1, q] / scored.n2,
                      sa[p, 1, q] / scored.n2 + sb[p, 0, q] / scored.n1) + penalty[p]


def score_screened(m: Matching, level: Level, penalty: FloatArray, free: FreeTest | None,
                   bound: float, counts: dict[str, int]) -> Scores:
    """Every candidate ranked by the screening objective; the best ranked re-scored exactly
    until one is accepted and no further one can come near it."""
    tips = m.tips[:1] if m.same_tips else m.tips
    areas = extract_areas(m.cloud, m.tree, level.pairs, level.pointing, m.tip,
                          screen=m.screen, targets=len(tips))
    scored = _scored(areas, m.min_points, counts)
    best = _Best(free or _all_free, bound)
    if len(scored.index) == 0:
        return _finish([], [], penalty, len(level.ts), best)
    t = len(level.ts)
    screen = screen_objectives(m, areas, scored, level, penalty)
    order = np.lexsort((scored.index, screen))
    index: list[int] = []
    parts: list[FloatArray] = []
    start, batch = 0, RERANK_MIN
    while start < len(order):
        if len(index) >= RERANK_MIN and np.isfinite(best.value) and (
                len(index) >= RERANK_MAX or screen[order[start]] > best.value * (1 + RERANK_SLACK)):
            break
        k = scored.index[order[start:start + batch]]
        start += len(k)
        batch = min(2 * batch, RERANK_MAX)
        got = _gammas(m, *_areas_of(areas, k, t))
        index.extend(int(x) for x in k)
        parts.append(got)
        best.offer(k, costs(got) + penalty[k // t], _swapped(got))
    counts["rejected"] += sum(not v for v in best.tested.values())
    rescored = len(index)
    counts["pruned"] += len(scored.index) - rescored
    return _finish(index, parts, penalty, t, best)


#: Candidates the ranking of a grasp centre tests with the gripper at most, in screened order,
#: looking for one it accepts (the ranking is a coarse estimate; level 1 then searches the
#: best-ranked centres in full).
RANK_CHECKS = 16


def screened_best(m: Matching, level: Level, penalty: FloatArray, free: FreeTest | None,
                  counts: dict[str, int]) -> float:
    """The screening objective of a level's best candidate the ``free`` test accepts (inf when
    none of the ``RANK_CHECKS`` best-screened is accepted): the screen alone, no exact γ, for
    ranking grasp centres by a coarse first level."""
    tips = m.tips[:1] if m.same_tips else m.tips
    areas = extract_areas(m.cloud, m.tree, level.pairs, level.pointing, m.tip,
                          screen=m.screen, targets=len(tips))
    scored = _scored(areas, m.min_points, counts)
    if len(scored.index) == 0:
        return float("inf")
    screen = screen_objectives(m, areas, scored, level, penalty)
    order = np.lexsort((scored.index, screen))[:RANK_CHECKS]
    if free is None:
        return float(screen[order[0]])
    swapped = _screen_swapped(areas, scored, level)
    for start in range(0, len(order), FREE_BATCH):
        chunk = order[start:start + FREE_BATCH]
        ok = free(scored.index[chunk], swapped[chunk])
        counts["rejected"] += int((~ok).sum())
        if ok.any():
            return float(screen[chunk[int(np.argmax(ok))]])
    return float("inf")


def _screen_swapped(areas: CandidateAreas, scored: _Scored, level: Level) -> np.ndarray:
    """(n,) bool: by the screen, tip a is cheaper on c2 (the finger swap of eq. 12)."""
    t = len(level.ts)
    sa = areas.screen[0].reshape(len(level.pairs), 2, t)
    sb = areas.screen[-1].reshape(len(level.pairs), 2, t)
    p, q = scored.index // t, scored.index % t
    return np.asarray(sa[p, 1, q] / scored.n2 + sb[p, 0, q] / scored.n1
                      < sa[p, 0, q] / scored.n1 + sb[p, 1, q] / scored.n2)


#: The exact method scores candidate areas in BOUND_STRIDE interleaved point subsets; after each
#: subset, the partial sums bound γ from below and candidates that cannot beat the best are
#: dropped before the rest of their points are queried. The FIRST_BATCH most promising
#: candidates are evaluated in full first so that there is a best to beat.
BOUND_STRIDE = 8
FIRST_BATCH = 32


@dataclass
class _Bounds:
    """Partial sums of eq. 3's squared z-differences per candidate and (tip, side) over the
    point subsets ``offset::BOUND_STRIDE`` seen so far: every term is ≥ 0, so a sum divided by
    the area's size bounds its γ from below."""

    areas1: list[FloatArray]
    areas2: list[FloatArray]
    n1: FloatArray
    n2: FloatArray
    penalty: FloatArray
    sums: FloatArray  # (candidates, 4): a1, b2, a2, b1

    def add(self, m: Matching, idx: np.ndarray, offset: int) -> None:
        ta, tb = m.tips[0].target, m.tips[1].target
        sub1 = [self.areas1[i] for i in idx]
        sub2 = [self.areas2[i] for i in idx]
        a1 = ta.partial_sums(sub1, BOUND_STRIDE, offset)
        a2 = ta.partial_sums(sub2, BOUND_STRIDE, offset)
        b1 = a1 if m.same_tips else tb.partial_sums(sub1, BOUND_STRIDE, offset)
        b2 = a2 if m.same_tips else tb.partial_sums(sub2, BOUND_STRIDE, offset)
        self.sums[idx] += np.column_stack([a1, b2, a2, b1])

    def lower(self, idx: np.ndarray) -> FloatArray:
        """A lower bound of each candidate's objective."""
        s, n1, n2 = self.sums[idx], self.n1[idx], self.n2[idx]
        return (np.minimum(s[:, 0] / n1 + s[:, 1] / n2, s[:, 2] / n2 + s[:, 3] / n1)
                + self.penalty[idx]) * (1.0 - 1e-12)  # rounding slack


def score_exact(m: Matching, level: Level, penalty: FloatArray, free: FreeTest | None,
                bound: float, counts: dict[str, int]) -> Scores:
    """The reference's candidates, batched, pruned exactly against the best accepted one."""
    areas = extract_areas(m.cloud, m.tree, level.pairs, level.pointing, m.tip)
    scored = _scored(areas, m.min_points, counts)
    best = _Best(free or _all_free, bound)
    if len(scored.index) == 0:
        return _finish([], [], penalty, len(level.ts), best)
    t = len(level.ts)
    a1, a2 = _areas_of(areas, scored.index, t)
    bounds = _Bounds(areas1=a1, areas2=a2, n1=scored.n1, n2=scored.n2,
                     penalty=penalty[scored.index // t], sums=np.zeros((len(scored.index), 4)))
    index: list[int] = []
    parts: list[FloatArray] = []
    evaluated = np.zeros(len(scored.index), dtype=bool)

    def evaluate(idx: np.ndarray) -> None:
        got = _gammas(m, [bounds.areas1[i] for i in idx], [bounds.areas2[i] for i in idx])
        k = scored.index[idx]
        index.extend(int(x) for x in k)
        parts.append(got)
        evaluated[idx] = True
        best.offer(k, costs(got) + penalty[k // t], _swapped(got))

    everyone = np.arange(len(scored.index))
    bounds.add(m, everyone, 0)
    first = np.argsort(bounds.lower(everyone), kind="stable")[:FIRST_BATCH]
    first = first[bounds.lower(first) <= best.value]
    if len(first):
        evaluate(first)
    for offset in range(1, BOUND_STRIDE):
        alive = everyone[~evaluated]
        alive = alive[bounds.lower(alive) <= best.value]
        if len(alive) == 0:
            break
        bounds.add(m, alive, offset)
    alive = everyone[~evaluated]
    alive = alive[np.argsort(bounds.lower(alive), kind="stable")]
    start, batch = 0, FIRST_BATCH
    while start < len(alive):
        chunk = alive[start:start + batch]
        chunk = chunk[bounds.lower(chunk) <= best.value]  # full γ only where it can still win
        start += batch
        batch *= 2
        if len(chunk):
            evaluate(chunk)
    counts["pruned"] += len(scored.index) - len(index)
    counts["rejected"] += sum(not v for v in best.tested.values())
    return _finish(index, parts, penalty, t, best)


METHODS = {"screened": score_screened, "exact": score_exact, "reference": score_reference}
