"""Contact primitives: optimal clustering of contact areas (eq. 4-5, Algorithm 1) and the elbow.

The clustering minimises the sum of in-class differences ``Σ_k Γ(Q_k)`` over all assignments of
N contact areas to K classes, where ``Γ(Q) = Σ_{j≠k ∈ Q} γ_jk`` counts ordered pairs (each
unordered pair twice; DESIGN.md). Three methods:

``ucs``
    Algorithm 1 as written: uniform-cost (Dijkstra) search over the assignment tree, one area per
    level, edge cost eq. 5. The only addition is relabelling symmetry: a new class may be opened
    only as the next unused label (classes are interchangeable). Every leaf has exactly K
    non-empty classes (a child is pushed only if enough areas remain to fill the unused ones).
``exact``
    Depth-first branch and bound with Russian-doll suffix bounds maxed with a class-size bound
    (:mod:`tipforge.branch_and_bound`), from the heuristic's incumbent. Same optimum as
    ``ucs``, proven.
``heuristic``
    k-medoids++ seeding, then single-area moves and pairwise swaps until no move improves,
    restarted many times. Not proven: ``optimal=False`` with a lower bound (the sum of the
    smallest pair differences a partition into K classes must contain) so the gap is known.

Every search has a budget (``max_expansions``, ``time_limit``); one that runs out returns the
best assignment it has, never worse than the heuristic's, with ``optimal=False`` and a status
saying which budget ran out.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from tipforge.branch_and_bound import (
    BOUND_RTOL,
    BranchAndBound,
    BudgetExhausted,
    search_order,
    split_to_k,
)
from tipforge.checks import FloatArray
from tipforge.defaults import SYMMETRY_RTOL
from tipforge.errors import TipforgeError

#: Default search budgets: generous for the paper's size (N = 12 takes milliseconds) and bounded
#: so that a call on a large N returns instead of hanging.
DEFAULT_MAX_EXPANSIONS = 50_000_000
DEFAULT_TIME_LIMIT = 600.0
#: Heuristic restarts (each a k-medoids++ seed and a local search to a local optimum).
DEFAULT_RESTARTS = 64


class ClusteringError(TipforgeError):
    """Bad input to the clustering (matrix, K, method)."""


@dataclass(frozen=True)
class Clustering:
    """A clustering of N contact areas into K contact primitives.

    Attributes
    ----------
    labels : (N,) int
        Class of each area, numbered by first appearance (area 0 is in class 0).
    cost : float
        ``in_class_difference(gamma, labels)``, m² (ordered pairs).
    optimal : bool
        True only when the search proved that no assignment has a lower cost.
    expanded : int
        Search nodes expanded (``ucs``, ``exact``) or local-search moves evaluated in batches
        (``heuristic``: one per restart iteration).
    seconds : float
    method : str
    lower_bound : float
        A proven lower bound on the optimal cost (equal to ``cost`` when optimal).
    status : str
        ``"optimal"``, ``"heuristic"``, ``"max_expansions"`` or ``"time_limit"``.
    """

    labels: np.ndarray
    cost: float
    optimal: bool
    expanded: int
    seconds: float
    method: str
    lower_bound: float
    status: str
    k: int = field(default=0)

    @property
    def gap(self) -> float:
        """Relative gap ``(cost - lower_bound) / cost`` (0 when proven optimal)."""
        return 0.0 if self.cost <= 0 else max(0.0, (self.cost - self.lower_bound) / self.cost)


def check_gamma(gamma: ArrayLike) -> FloatArray:
    """Return ``gamma`` as a valid (N, N) difference matrix: square, finite, non-negative,
    symmetric to ``SYMMETRY_RTOL`` (1e-9 relative), zero diagonal."""
    g = np.asarray(gamma, dtype=np.float64)
    if g.ndim != 2 or g.shape[0] != g.shape[1]:
        raise ClusteringError(f"Expected a square (N, N) difference matrix, got shape {g.shape}")
    if g.shape[0] == 0:
        raise ClusteringError("Expected at least one contact area, got an empty matrix")
    if not np.all(np.isfinite(g)):
        i, j = np.argwhere(~np.isfinite(g))[0]
        raise ClusteringError(f"Expected finite differences, got gamma[{i}, {j}] = {g[i, j]}")
    if np.any(g < 0):
        i, j = np.argwhere(g < 0)[0]
        raise ClusteringError(f"Expected non-negative differences, got gamma[{i}, {j}] = "
                              f"{g[i, j]}")
    scale = max(float(np.max(np.abs(g))), np.finfo(float).tiny)
    asym = np.abs(g - g.T)
    if np.max(asym) > SYMMETRY_RTOL * scale:
        i, j = np.unravel_index(int(np.argmax(asym)), g.shape)
        raise ClusteringError(f"Expected a symmetric difference matrix, got gamma[{i}, {j}] = "
                              f"{g[i, j]} and gamma[{j}, {i}] = {g[j, i]}")
    if np.any(np.diag(g) != 0):
        i = int(np.flatnonzero(np.diag(g))[0])
        raise ClusteringError(f"Expected a zero diagonal, got gamma[{i}, {i}] = {g[i, i]}")
    return 0.5 * (g + g.T)


def _check_k(k: int, n: int) -> int:
    if isinstance(k, bool) or int(k) != k or not 1 <= int(k) <= n:
        raise ClusteringError(f"Expected the number of primitives K in [1, {n}], got {k!r}")
    return int(k)


def canonical_labels(labels: ArrayLike) -> np.ndarray:
    """Renumber classes by first appearance (the first area is class 0)."""
    lab = np.asarray(labels).reshape(-1)
    _, first = np.unique(lab, return_index=True)
    order = lab[np.sort(first)]
    mapping = {int(old): new for new, old in enumerate(order)}
    return np.array([mapping[int(x)] for x in lab], dtype=np.int64)


def in_class_difference(gamma: ArrayLike, labels: ArrayLike) -> float:
    """``Σ_k Γ(Q_k)`` (eq. 4 summed over classes): γ over ordered pairs in the same class."""
    g = np.asarray(gamma, dtype=np.float64)
    lab = np.asarray(labels).reshape(-1)
    if g.ndim != 2 or g.shape[0] != g.shape[1] or len(lab) != g.shape[0]:
        raise ClusteringError(f"Expected an (N, N) matrix and N labels, got {g.shape} and "
                              f"{lab.shape}")
    same = lab[:, None] == lab[None, :]
    np.fill_diagonal(same, False)
    return float(np.sum(g[same]))


def mean_pairwise_difference(gamma: ArrayLike, labels: ArrayLike) -> float:
    """The elbow's ``W = Σ_k Γ(Q_k) / Σ_k |Q_k|(|Q_k| - 1)``: NaN when no class has a pair."""
    lab = np.asarray(labels).reshape(-1)
    _, counts = np.unique(lab, return_counts=True)
    pairs = int(np.sum(counts * (counts - 1)))
    return float("nan") if pairs == 0 else in_class_difference(gamma, lab) / pairs


def _count_lower_bound(g: FloatArray, k: int) -> float:
    """Any partition of N areas into K classes has at least P = Σ s_c(s_c - 1) ordered in-class
    pairs, fewest when the sizes are balanced; the cost is at least the P smallest off-diagonal
    entries of γ."""
    n = len(g)
    sizes = np.full(k, n // k)
    sizes[: n % k] += 1
    pairs = int(np.sum(sizes * (sizes - 1)))
    if pairs == 0:
        return 0.0
    off = g[~np.eye(n, dtype=bool)]
    return float(np.sum(np.partition(off, pairs - 1)[:pairs]))


def _result(g: FloatArray, labels: ArrayLike, k: int, optimal: bool, expanded: int, t0: float,
            method: str, lower_bound: float, status: str) -> Clustering:
    lab = canonical_labels(labels)
    cost = in_class_difference(g, lab)
    return Clustering(labels=lab, cost=cost, optimal=optimal, expanded=int(expanded),
                      seconds=time.perf_counter() - t0, method=method,
                      lower_bound=cost if optimal else min(lower_bound, cost), status=status,
                      k=k)


# --- heuristic ----------------------------------------------------------------------------------

def _local_search(g: FloatArray, labels: np.ndarray, k: int) -> tuple[np.ndarray, int]:
    """Single-area moves, then pairwise swaps, until neither improves. Returns labels and the
    number of improving steps. ``S[c, j] = Σ_{i ∈ c} γ_ij`` is kept incrementally."""
    n = len(g)
    lab = labels.copy()
    s = np.zeros((k, n))
    np.add.at(s, lab, g)
    counts = np.bincount(lab, minlength=k)
    steps = 0
    idx = np.arange(n)
    while True:
        own = s[lab, idx]
        # moving area a from its class to c changes the cost by 2 (S[c, a] - S[lab[a], a])
        delta = s - own[None, :]
        delta[lab, idx] = 0.0
        delta[:, counts[lab] <= 1] = 0.0  # never empty a class
        c, a = np.unravel_index(int(np.argmin(delta)), delta.shape)
        if delta[c, a] < -BOUND_RTOL * max(float(own.max()), 1e-300):
            old = lab[a]
            s[old] -= g[a]
            s[c] += g[a]
            counts[old] -= 1
            counts[c] += 1
            lab[a] = c
            steps += 1
            continue
        # swap a (class p) and b (class q): 2 (S[q,a] - S[p,a] + S[p,b] - S[q,b] - 2 γ_ab)
        gain_a = s[:, idx] - own[None, :]            # [c, a]: S[c, a] - S[lab[a], a]
        sw = gain_a[lab][:, :].T                     # [a, b]: S[lab[b], a] - S[lab[a], a]
        swap = sw + sw.T - 2.0 * g
        swap[lab[:, None] == lab[None, :]] = 0.0
        a, b = np.unravel_index(int(np.argmin(swap)), swap.shape)
        if swap[a, b] < -BOUND_RTOL * max(float(own.max()), 1e-300):
            p, q = lab[a], lab[b]
            s[p] += g[b] - g[a]
            s[q] += g[a] - g[b]
            lab[a], lab[b] = q, p
            steps += 1
            continue
        return lab, steps


def _seed(g: FloatArray, k: int, gen: np.random.Generator) -> np.ndarray:
    """k-medoids++: medoids drawn with probability ∝ difference to the nearest chosen one,
    every area assigned to its closest medoid (each medoid keeps its own class)."""
    n = len(g)
    medoids = [int(gen.integers(n))]
    for _ in range(1, k):
        d = np.min(g[medoids], axis=0)
        d[medoids] = 0.0
        total = d.sum()
        pick = int(gen.choice(n, p=d / total)) if total > 0 else int(
            gen.choice(np.setdiff1d(np.arange(n), medoids)))
        medoids.append(pick)
    lab = np.argmin(g[medoids], axis=0)
    lab[medoids] = np.arange(k)
    return lab


def _heuristic(g: FloatArray, k: int, restarts: int, gen: np.random.Generator,
               deadline: float) -> tuple[np.ndarray, int]:
    best, best_cost, steps = None, np.inf, 0
    for r in range(max(1, restarts)):
        lab, st = _local_search(g, _seed(g, k, gen), k)
        steps += st + 1
        cost = in_class_difference(g, lab)
        if cost < best_cost:
            best, best_cost = lab, cost
        if time.perf_counter() > deadline and r > 0:
            break
    if best is None:  # the loop runs at least once (r = 0 never breaks)
        raise RuntimeError("clustering: the restarts produced no assignment")
    return best, steps


# --- Algorithm 1 (uniform-cost search) -----------------------------------------------------------

def _ucs(g: FloatArray, k: int, max_expansions: int, deadline: float
         ) -> tuple[tuple[int, ...] | None, int, float]:
    """Dijkstra over the assignment tree. Returns (labels or None, expanded, frontier bound)."""
    n = len(g)
    counter = itertools.count()
    queue: list[tuple[float, int, tuple[int, ...]]] = [(0.0, next(counter), ())]
    expanded = 0
    while queue:
        cost, _, labels = heapq.heappop(queue)
        depth = len(labels)
        if depth == n:
            return labels, expanded, cost
        if expanded >= max_expansions or (expanded % 4096 == 0 and time.perf_counter() > deadline):
            return None, expanded, cost
        expanded += 1
        used = max(labels) + 1 if labels else 0
        remaining = n - depth - 1
        row = g[depth]
        for c in range(min(used + 1, k)):
            new_used = max(used, c + 1)
            if remaining < k - new_used:
                continue  # not enough areas left to open the unused classes
            # eq. 5: the child's Γ minus the parent's (ordered pairs: twice each new pair)
            step = 2.0 * sum(row[i] for i in range(depth) if labels[i] == c)
            heapq.heappush(queue, (cost + step, next(counter), (*labels, c)))
    raise AssertionError("the assignment tree has a leaf for every K <= N")


#: Clustering methods: "exact" (branch and bound, proves optimality), "ucs" (Algorithm 1, the
#: reference), "heuristic" (for large N).
METHODS = ("exact", "ucs", "heuristic")


def cluster(
    gamma: ArrayLike,
    k: int,
    method: str = "exact",
    max_expansions: int = DEFAULT_MAX_EXPANSIONS,
    time_limit: float = DEFAULT_TIME_LIMIT,
    restarts: int = DEFAULT_RESTARTS,
    rng: np.random.Generator | int | None = 0,
) -> Clustering:
    """Cluster N contact areas into K contact primitives minimising ``Σ_k Γ(Q_k)``.

    Parameters
    ----------
    gamma : (N, N) float
        The difference matrix (symmetric, non-negative, zero diagonal).
    k : int, 1 ≤ K ≤ N
    method : ``"exact"`` (default), ``"ucs"`` (Algorithm 1, the reference) or ``"heuristic"``.
    max_expansions, time_limit : search budgets; when one runs out the best assignment found
        (never worse than the heuristic's) is returned with ``optimal=False``.
    restarts : heuristic restarts (also used for the exact method's incumbent).
    rng : seed of the heuristic's restarts.
    """
    t0 = time.perf_counter()
    g = check_gamma(gamma)
    n = len(g)
    k = _check_k(k, n)
    _check_search(method, max_expansions, time_limit)
    deadline = t0 + float(time_limit)
    gen = np.random.default_rng(rng)
    count_lb = _count_lower_bound(g, k)

    if k == n or k == 1:  # one assignment up to relabelling
        lab = np.arange(n) if k == n else np.zeros(n, dtype=np.int64)
        return _result(g, lab, k, True, 0, t0, method, 0.0, "optimal")

    if method == "heuristic":
        lab, steps = _heuristic(g, k, restarts, gen, deadline)
        return _result(g, lab, k, False, steps, t0, method, count_lb, "heuristic")

    if method == "ucs":
        return _cluster_ucs(g, k, max_expansions, deadline, restarts, rng, count_lb, t0)
    return _cluster_exact(g, k, max_expansions, deadline, restarts, rng, gen, count_lb, t0)


def _check_search(method: str, max_expansions: int, time_limit: float) -> None:
    """Raise :class:`ClusteringError` unless ``method`` is one of ``METHODS`` and both budgets
    are positive."""
    if method not in METHODS:
        raise ClusteringError(f"Expected method 'exact', 'ucs' or 'heuristic', got {method!r}")
    if int(max_expansions) < 1:
        raise ClusteringError(f"Expected max_expansions ≥ 1, got {max_expansions!r}")
    if not time_limit > 0:
        raise ClusteringError(f"Expected time_limit > 0 seconds, got {time_limit!r}")


def _cluster_ucs(g: FloatArray, k: int, max_expansions: int, deadline: float, restarts: int,
                 rng: np.random.Generator | int | None, count_lb: float, t0: float
                 ) -> Clustering:
    """``method="ucs"``: Algorithm 1, or when a budget runs out the heuristic's assignment."""
    labels, expanded, frontier = _ucs(g, k, int(max_expansions), deadline)
    if labels is not None:
        return _result(g, labels, k, True, expanded, t0, "ucs", 0.0, "optimal")
    status = "max_expansions" if expanded >= max_expansions else "time_limit"
    lab, _ = _heuristic(g, k, restarts, np.random.default_rng(rng), np.inf)
    # Dijkstra's frontier minimum is a lower bound on every leaf still below it.
    return _result(g, lab, k, False, expanded, t0, "ucs", max(frontier, count_lb), status)


def _cluster_exact(g: FloatArray, k: int, max_expansions: int, deadline: float, restarts: int,
                   rng: np.random.Generator | int | None, gen: np.random.Generator,
                   count_lb: float, t0: float) -> Clustering:
    """``method="exact"``: the branch and bound on the areas in its search order, or when a
    budget runs out the better of its incumbent and the heuristic's full restarts."""
    incumbent, _ = _heuristic(g, k, max(4, restarts // 4), gen, deadline)
    order = search_order(g)
    bb = BranchAndBound(g[np.ix_(order, order)], k, int(max_expansions), deadline)
    try:
        lab_ordered, _ = bb.run(incumbent[order])
    except BudgetExhausted as exc:
        # The largest solved suffix's optimum bounds the whole problem from below.
        solved = bb.suffix_opt[1:][bb.suffix_opt[1:] > 0]
        lb = max(count_lb, float(solved.max()) if len(solved) else 0.0)
        # The search ran out before it improved on its quick incumbent: spend the heuristic's
        # full restarts so the answer is never worse than method="heuristic" with this seed.
        full, _ = _heuristic(g, k, restarts, np.random.default_rng(rng), np.inf)
        if in_class_difference(g, full) < in_class_difference(g, incumbent):
            incumbent = full
        return _result(g, incumbent, k, False, bb.expanded, t0, "exact", lb, str(exc))
    lab = np.empty(len(g), dtype=np.int64)
    lab[order] = lab_ordered
    return _result(g, split_to_k(g, lab, k), k, True, bb.expanded, t0, "exact", 0.0, "optimal")


# --- the elbow ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Elbow:
    """The elbow curve W(K) for K = 1..k_max and the chosen K.

    Attributes
    ----------
    ks : (k_max,) int
    w : (k_max,) float
        Mean pairwise in-class difference ``W`` per K (NaN where no class has a pair: K = N).
    clusterings : the clustering for each K.
    chosen : int
        The K at the knee (see :func:`knee`).
    """

    ks: np.ndarray
    w: FloatArray
    clusterings: tuple[Clustering, ...]
    chosen: int

    @property
    def best(self) -> Clustering:
        """The clustering at the chosen K."""
        return self.clusterings[self.chosen - 1]


def knee(ks: ArrayLike, w: ArrayLike) -> int:
    """K at the knee of a decreasing W(K) curve: the Kneedle rule (Satopää et al., 2011) without
    its smoothing and threshold, i.e. the point farthest below the chord from the first to the
    last defined point after scaling both axes to [0, 1]. With at most a dozen points there is
    nothing to smooth, and the threshold only matters for online detection. Undefined (NaN)
    points are ignored; with fewer than 3 defined points, or a flat curve, K = the first one."""
    kk = np.asarray(ks, dtype=np.float64)
    ww = np.asarray(w, dtype=np.float64)
    ok = np.isfinite(ww)
    kk, ww = kk[ok], ww[ok]
    if len(kk) < 3 or np.ptp(ww) == 0:
        return int(kk[0]) if len(kk) else 1
    x = (kk - kk[0]) / (kk[-1] - kk[0])
    y = (ww - ww.min()) / np.ptp(ww)
    chord = y[0] + (y[-1] - y[0]) * x
    return int(kk[int(np.argmax(chord - y))])


def elbow(gamma: ArrayLike, k_max: int, method: str = "exact", **kwargs: object) -> Elbow:
    """Cluster for K = 1..k_max and choose K at the knee of W(K) (Section III-B)."""
    g = check_gamma(gamma)
    k_max = _check_k(k_max, len(g))
    results = [cluster(g, k, method=method, **kwargs) for k in range(1, k_max + 1)]  # type: ignore[arg-type]
    return elbow_of(g, results)


def elbow_of(gamma: ArrayLike, clusterings: Sequence[Clustering]) -> Elbow:
    """The elbow curve of clusterings already computed for K = 1..k_max (one per K, in order),
    e.g. by parallel tasks."""
    g = check_gamma(gamma)
    ks = np.array([c.k for c in clusterings], dtype=np.int64)
    if len(ks) == 0 or not np.array_equal(ks, np.arange(1, len(ks) + 1)):
        raise ClusteringError(f"Expected clusterings for K = 1..k_max in order, got K = "
                              f"{ks.tolist()}")
    for c in clusterings:
        if len(c.labels) != len(g):
            raise ClusteringError(f"Expected clusterings of the {len(g)} areas of the matrix, "
                                  f"got one of {len(c.labels)} (K = {c.k})")
    w = np.array([mean_pairwise_difference(g, c.labels) for c in clusterings])
    return Elbow(ks=ks, w=w, clusterings=tuple(clusterings), chosen=knee(ks, w))


def adjusted_rand_index(a: ArrayLike, b: ArrayLike) -> float:
    """Adjusted Rand index of two labellings (Hubert and Arabie, 1985): 1 for identical
    partitions, about 0 for independent ones."""
    la, lb = np.asarray(a).reshape(-1), np.asarray(b).reshape(-1)
    if la.shape != lb.shape:
        raise ClusteringError(f"Expected labellings of equal length, got {la.shape} and "
                              f"{lb.shape}")
    _, ia = np.unique(la, return_inverse=True)
    _, ib = np.unique(lb, return_inverse=True)
    table = np.zeros((ia.max() + 1, ib.max() + 1))
    np.add.at(table, (ia, ib), 1)

    def pairs(x: np.ndarray) -> float:
        return float(np.sum(x * (x - 1) / 2))

    total = pairs(np.array([len(la)]))
    index, sa, sb = pairs(table), pairs(table.sum(axis=1)), pairs(table.sum(axis=0))
    expected = sa * sb / total if total else 0.0
    top = 0.5 * (sa + sb) - expected
    return 1.0 if top == 0 else (index - expected) / top
