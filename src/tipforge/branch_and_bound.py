"""The exact method of the contact-primitive clustering: depth-first branch and bound.

The search minimises ``Σ_k Γ(Q_k)`` over assignments of N areas to at most K classes (the caller
splits an optimum into exactly K, :func:`split_to_k`), with Russian-doll bounds: the
subproblems on the last 1, 2, ..., N areas are solved exactly first, so at a node with areas
``t..N-1`` unassigned the bound is ``cost so far + Σ_{j ≥ t} min_c 2·S[c, j] + opt(t..N-1)``,
where ``S[c, j]`` is the running sum of γ between class c and area j (kept incrementally:
expanding a node is O(K) plus one row update). The first term of the bound counts
assigned-unassigned pairs, the second unassigned-unassigned pairs; they are disjoint, so the
bound is admissible. It is maxed with a class-size bound that couples the two: a class c that
takes m of the unassigned areas pays at least its m smallest ``2 S[c, j]`` plus ``G(m)``, the
smallest in-class difference of any m unassigned areas (exact by subset enumeration for
suffixes of up to ``EXACT_SUBSET_AREAS`` areas, a recursive lower bound beyond); with G replaced
by its lower convex hull every class's cost is convex in m, so the cheapest split into class
sizes is the sum of the smallest increments over all classes. The Russian-doll bound lets every
area take its cheapest class for free; this one charges areas that crowd into one class for
their pairs (measured on uniform random N = 16, K = 4: 11-36× fewer expansions than the
Russian-doll bound alone). The incumbent comes from the caller (the clustering's heuristic).

A search that runs out of its budget raises :class:`BudgetExhausted`.
"""

from __future__ import annotations

import time

import numpy as np

from tipforge.checks import FloatArray

#: Relative slack when comparing a bound with the incumbent: float rounding of sums of γ.
BOUND_RTOL = 1e-12


class BudgetExhausted(Exception):
    """The search ran out of a budget; the message says which (``"max_expansions"`` or
    ``"time_limit"``), and is the clustering's status."""


class _SuffixBudget(Exception):
    """A suffix subproblem cost more than the bound it buys is worth (see ``run``)."""


#: A suffix subproblem may expand at most this many nodes, or as many as all suffixes before it
#: together, whichever is more. Suffixes of similar areas with K larger than their number of
#: distinct geometries ask to split sampling noise, which is as hard as a uniform random
#: instance and buys almost nothing: their bound is then the next shorter suffix's (removing an
#: area never raises the optimum). Measured: training-like N = 30, K = 4 went from over 60 s to
#: a fraction of a second; uniform instances keep every suffix.
SUFFIX_MIN_BUDGET = 20_000


#: Suffixes of at most this many areas get the exact smallest in-class difference of every class
#: size by enumerating their 2^m subsets (2^20 doubles: 8 MB, about 0.1 s); longer suffixes get
#: a recursive lower bound of it.
EXACT_SUBSET_AREAS = 20


def size_increments(g: FloatArray) -> list[FloatArray]:
    """For each suffix start s, the increments of a convex lower bound of
    ``G_s(m) = min over m-subsets T of areas s..N-1 of Γ(T)``, m = 0..N-s.

    Used by the class-size bound: after the areas before s are assigned, a class c that takes
    m of the remaining areas pays at least the m smallest of its increments ``2 S[c, j]`` plus
    ``G_s(m)``. With ``G_s`` replaced by its lower convex hull each class's cost is convex in m,
    so the cheapest split of the remaining areas into class sizes is the sum of the smallest
    (N - s) increments over all classes. This counts what the Russian-doll bound cannot: areas
    that all prefer the same class must share it, and pay their pairs.
    """
    n = len(g)
    out: list[FloatArray] = [np.zeros(0)] * (n + 1)
    cost = np.zeros(1)                      # Γ of every subset of the current suffix
    count = np.zeros(1, dtype=np.int64)     # its size
    best = np.zeros(1)                      # G of the current suffix, by size
    for start in range(n - 1, -1, -1):
        m_prev = n - start - 1
        later = g[start, start + 1:]
        if m_prev < EXACT_SUBSET_AREAS:
            # subsets of start..N-1: those of start+1..N-1, without and with `start`
            # (bit b of a mask is area N-1-b, so `start` is the new highest bit)
            w = np.zeros(1)
            for b in range(m_prev):
                w = np.concatenate([w, w + g[start, n - 1 - b]])
            cost = np.concatenate([cost, cost + 2.0 * w])
            count = np.concatenate([count, count + 1])
            best = np.full(m_prev + 2, np.inf)
            np.minimum.at(best, count, cost)
        else:
            # T either leaves `start` out, or holds it and m-1 later areas: then Γ(T) is at
            # least G(m-1) of the later areas plus twice the m-1 smallest γ from `start`
            smallest = np.concatenate([[0.0], np.cumsum(np.sort(later))])
            with_start = np.concatenate([[np.inf], best + 2.0 * smallest])
            best = np.minimum(np.concatenate([best, [np.inf]]), with_start)
        out[start] = np.diff(_lower_convex_hull(best))
    return out


def _lower_convex_hull(values: FloatArray) -> FloatArray:
    """The greatest convex sequence below ``values`` (values at 0..m)."""
    hull: list[int] = []
    for i in range(len(values)):
        while len(hull) >= 2:
            a, b = hull[-2], hull[-1]
            if (values[b] - values[a]) * (i - a) >= (values[i] - values[a]) * (b - a):
                hull.pop()
            else:
                break
        hull.append(i)
    return np.interp(np.arange(len(values)), hull, values[hull])


def _class_size_bound(s: FloatArray, row: FloatArray, rest: int, child: FloatArray,
                      increments: FloatArray) -> FloatArray:
    """The class-size bound (module doc) of each child of a node: the node's area put in class
    c, for each of the C classes it may take, with areas ``rest..N-1`` still unassigned.

    s : (K, N) float
        ``S[c, j]`` before the node's area is placed.
    row : (N,) float
        γ between the node's area and every area.
    child : (C,) float
        Each child's cost so far.
    increments : (N - rest,) float
        ``size_increments(g)[rest]``.

    Returns (C,) float: each child's cost so far plus the cheapest split of the unassigned areas
    into class sizes.
    """
    n_opt = len(child)
    children = np.arange(n_opt)
    base = 2.0 * np.sort(s[:, rest:], axis=1) + increments
    moved = 2.0 * np.sort(s[:n_opt, rest:] + row[rest:], axis=1) + increments
    per_child = np.repeat(base[None], n_opt, axis=0)
    per_child[children, children] = moved
    m = len(row) - rest
    flat = per_child.reshape(n_opt, -1)
    return child + np.partition(flat, m - 1, axis=1)[:, :m].sum(axis=1)


def _assigned_unassigned_bound(s: FloatArray, row: FloatArray, rest: int, used: int
                               ) -> FloatArray:
    """The first term of the Russian-doll bound (module doc) for each of the K children of a
    node: after putting the node's area in class c, every later area j adds at least
    ``2 min_c' S'[c', j]``, with S' = S plus γ of the node's area on row c; computed for all c at
    once.

    s : (K, N) float
        ``S[c, j]`` before the node's area is placed.
    row : (N,) float
        γ between the node's area and every area.
    used : int
        Classes in use before the node's area is placed: K, or K - 1 (the last child opens
        class K - 1).

    Returns (K,) float: the sum over ``j ≥ rest`` per child.
    """
    k = len(s)
    a = s[:, rest:]
    lo1 = a.min(axis=0)
    lo2 = np.partition(a, 1, axis=0)[1]
    excl = np.where(a.argmin(axis=0)[None, :] == np.arange(k)[:, None], lo2[None, :],
                    lo1[None, :])
    plus = np.minimum(excl, a + row[rest:][None, :])
    out = np.zeros(k)
    if used < k:  # the last child opens class k-1: that row was empty
        out[used] = 2.0 * float(np.sum(np.minimum(excl[used], row[rest:])))
        plus = plus[:used]
    out[: len(plus)] = 2.0 * plus.sum(axis=1)
    return out


class BranchAndBound:
    """Depth-first branch and bound with Russian-doll suffix bounds (see the module doc)."""

    def __init__(self, g: FloatArray, k: int, max_expansions: int, deadline: float) -> None:
        self.n, self.k = len(g), k
        self.g = g
        self.max_expansions, self.deadline = max_expansions, deadline
        self.expanded = 0
        self.suffix_opt = np.zeros(self.n + 1)
        self.suffix_limit = np.inf
        self.size_increments = size_increments(g)

    def _tick(self) -> None:
        self.expanded += 1
        if self.expanded >= self.max_expansions:
            raise BudgetExhausted("max_expansions")
        if self.expanded >= self.suffix_limit:
            raise _SuffixBudget
        if self.expanded % 2048 == 0 and time.perf_counter() > self.deadline:
            raise BudgetExhausted("time_limit")

    def solve_suffix(self, start: int, incumbent: np.ndarray) -> tuple[float, np.ndarray]:
        """Optimal ≤K-class clustering of areas start..N-1 (labels for those areas)."""
        n, k, g = self.n, self.k, self.g
        best_lab = incumbent.copy()
        sub = g[start:, start:]
        best = [float(np.sum(sub[best_lab[:, None] == best_lab[None, :]]))]
        lab = np.zeros(n - start, dtype=np.int64)
        s = np.zeros((k, n))  # S[c, j]: Σ γ between class c's assigned areas and area j
        suffix_opt = self.suffix_opt
        increments = self.size_increments

        def dfs(t: int, cost: float, used: int) -> None:
            # assign area t (absolute index); areas start..t-1 are assigned
            self._tick()
            row = g[t]
            n_opt = min(used + 1, k)
            steps = 2.0 * s[:n_opt, t]
            if used < k:
                steps[used] = 0.0
            child = cost + steps
            lbs = child + suffix_opt[t + 1]
            rest = t + 1
            if rest < n:
                if n_opt == k:
                    lbs += _assigned_unassigned_bound(s, row, rest, used)
                lbs = np.maximum(lbs, _class_size_bound(s, row, rest, child, increments[rest]))
            limit = best[0] * (1.0 - BOUND_RTOL)
            for c in np.argsort(lbs, kind="stable"):
                if lbs[c] >= limit:
                    break
                c = int(c)
                lab[t - start] = c
                if rest == n:
                    best[0] = float(child[c])
                    best_lab[:] = lab
                    limit = best[0] * (1.0 - BOUND_RTOL)
                    continue
                s[c] += row
                dfs(rest, float(child[c]), max(used, c + 1))
                s[c] -= row
                limit = best[0] * (1.0 - BOUND_RTOL)

        dfs(start, 0.0, 0)
        return best[0], best_lab

    def run(self, incumbent: np.ndarray) -> tuple[np.ndarray, float]:
        """Suffixes N-1, N-2, ..., 1, each warm-started from the next one's solution plus the
        new area in its cheapest class (or its own class), each within its budget; then the
        whole problem from the better of that warm start and the heuristic's incumbent.
        Returns labels and the optimum."""
        n, g = self.n, self.g
        lab = np.zeros(0, dtype=np.int64)
        for start in range(n - 1, 0, -1):
            row = g[start, start + 1:]
            used = int(lab.max()) + 1 if len(lab) else 0
            if used < self.k:
                first = used
            else:
                first = int(np.argmin([row[lab == c].sum() for c in range(used)]))
            warm = np.concatenate([[first], lab])
            self.suffix_limit = self.expanded + max(SUFFIX_MIN_BUDGET, self.expanded)
            try:
                opt, lab = self.solve_suffix(start, warm)
            except _SuffixBudget:
                self.suffix_opt[1:start + 1] = self.suffix_opt[start + 1]
                break
            self.suffix_opt[start] = opt
        self.suffix_limit = np.inf
        opt, lab = self.solve_suffix(0, incumbent)
        self.suffix_opt[0] = opt
        return lab, opt


def split_to_k(g: FloatArray, labels: np.ndarray, k: int) -> np.ndarray:
    """A ≤K-class optimum made exactly K classes: moving a member of a class with ≥ 2 areas to a
    new class never raises the cost (γ ≥ 0), so the result is still optimal."""
    lab = labels.copy()
    while len(np.unique(lab)) < k:
        counts = np.bincount(lab)
        big = np.flatnonzero(counts >= 2)
        best_a, best_gain = -1, -1.0
        for c in big:
            members = np.flatnonzero(lab == c)
            gains = g[np.ix_(members, members)].sum(axis=1)
            j = int(np.argmax(gains))
            if gains[j] > best_gain:
                best_a, best_gain = int(members[j]), float(gains[j])
        lab[best_a] = int(lab.max()) + 1
    return lab


def search_order(g: FloatArray) -> np.ndarray:
    """Branching order of the exact search: start from the area with the largest total
    difference, then repeatedly the area with the largest difference to those already chosen.
    Costly decisions come first, so the bound grows early; the suffixes the Russian-doll pass
    solves first are the mutually similar, cheap ones. Measured on uniform random N = 16, K = 4:
    1.4-1.8x fewer expansions than the input order, 3x fewer than the reverse."""
    n = len(g)
    order = [int(np.argmax(g.sum(axis=1)))]
    total = g[order[0]].copy()
    chosen = np.zeros(n, dtype=bool)
    chosen[order[0]] = True
    for _ in range(n - 1):
        masked = np.where(chosen, -np.inf, total)
        nxt = int(np.argmax(masked))
        order.append(nxt)
        chosen[nxt] = True
        total += g[nxt]
    return np.array(order)
