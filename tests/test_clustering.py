from __future__ import annotations

import itertools

import numpy as np
import pytest

from tipforge import branch_and_bound
from tipforge.catalog import load_catalog, shipped_catalog
from tipforge.clustering import (
    ClusteringError,
    adjusted_rand_index,
    canonical_labels,
    cluster,
    elbow,
    in_class_difference,
    knee,
    mean_pairwise_difference,
)
from tipforge.contact import TipShape, difference_matrix
from tipforge.training import catalog_areas


def brute_force(g: np.ndarray, k: int) -> float:
    """Every assignment with exactly K non-empty classes (area 0 fixed in class 0)."""
    n = len(g)
    best = np.inf
    for rest in itertools.product(range(k), repeat=n - 1):
        lab = (0, *rest)
        if len(set(lab)) == k:
            best = min(best, in_class_difference(g, lab))
    return best


def uniform(n: int, seed: int) -> np.ndarray:
    a = np.random.default_rng(seed).random((n, n))
    g = a + a.T
    np.fill_diagonal(g, 0)
    return g


def separated(n: int, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.normal(scale=5.0, size=(k, 2))
    pts = centres[rng.integers(k, size=n)] + rng.normal(scale=0.3, size=(n, 2))
    return np.sum((pts[:, None] - pts[None]) ** 2, axis=2)


INSTANCES = [(kind, n, k, seed) for kind in ("uniform", "separated") for n in (6, 8, 10)
             for k in (2, 3, 4) for seed in (0, 1)]


@pytest.mark.parametrize(("kind", "n", "k", "seed"), INSTANCES)
def test_exact_and_ucs_equal_brute_force_heuristic_never_below(kind, n, k, seed):
    g = uniform(n, seed) if kind == "uniform" else separated(n, k, seed)
    ref = brute_force(g, k)
    exact = cluster(g, k, method="exact")
    ucs = cluster(g, k, method="ucs")
    heur = cluster(g, k, method="heuristic")
    assert exact.optimal and ucs.optimal and not heur.optimal
    assert abs(exact.cost - ref) <= 1e-9 * max(1.0, ref)
    assert abs(ucs.cost - ref) <= 1e-9 * max(1.0, ref)
    assert heur.cost >= ref - 1e-9 * max(1.0, ref)
    assert heur.lower_bound <= ref + 1e-12
    for r in (exact, ucs, heur):
        assert len(np.unique(r.labels)) == k
        assert r.labels[0] == 0
        assert np.array_equal(r.labels, canonical_labels(r.labels))
        assert r.cost == in_class_difference(g, r.labels)


def smallest_in_class_difference(g: np.ndarray, start: int) -> np.ndarray:
    """G(m): the smallest Γ of any m of the areas start..N-1, m = 0..N-start, by enumeration."""
    areas = range(start, len(g))
    return np.array([min(g[np.ix_(t, t)].sum() for t in map(list, itertools.combinations(
        areas, m))) if m else 0.0 for m in range(len(areas) + 1)])


@pytest.mark.parametrize("exact_areas", [20, 3])
def test_class_size_bound_is_below_the_smallest_in_class_difference(monkeypatch, exact_areas):
    """The class-size bound's G, exact (subset enumeration) or recursive (suffixes longer than
    EXACT_SUBSET_AREAS), is a convex lower bound of the true smallest Γ per size."""
    monkeypatch.setattr(branch_and_bound, "EXACT_SUBSET_AREAS", exact_areas)
    g = uniform(9, 7)
    increments = branch_and_bound.size_increments(g)
    for start in range(len(g)):
        inc = increments[start]
        hull = np.concatenate([[0.0], np.cumsum(inc)])
        truth = smallest_in_class_difference(g, start)
        assert len(hull) == len(truth)
        assert np.all(hull <= truth + 1e-12)
        assert np.all(np.diff(inc) >= -1e-12)  # convex
        if len(g) - start <= exact_areas:
            assert hull[-1] == pytest.approx(truth[-1]) and hull[1] == 0.0


@pytest.mark.parametrize("exact_areas", [20, 2])
def test_exact_with_recursive_size_bound_equals_brute_force(monkeypatch, exact_areas):
    monkeypatch.setattr(branch_and_bound, "EXACT_SUBSET_AREAS", exact_areas)
    for seed, (n, k) in enumerate([(9, 3), (10, 4), (10, 2)]):
        g = uniform(n, 40 + seed)
        r = cluster(g, k)
        assert r.optimal and abs(r.cost - brute_force(g, k)) <= 1e-9 * r.cost


@pytest.mark.parametrize(("n", "k", "seed"), [(11, 3, 0), (12, 3, 1), (12, 4, 2), (13, 3, 3),
                                              (14, 2, 4), (14, 3, 5)])
def test_exact_equals_ucs_up_to_14(n, k, seed):
    g = uniform(n, seed)
    ucs = cluster(g, k, method="ucs", time_limit=60)
    exact = cluster(g, k)
    assert ucs.optimal and exact.optimal
    assert abs(exact.cost - ucs.cost) <= 1e-9 * ucs.cost
    assert exact.expanded < ucs.expanded


def test_budget_returns_best_so_far_not_worse_than_heuristic():
    g = uniform(18, 7)
    heur = cluster(g, 4, method="heuristic")
    for method in ("ucs", "exact"):
        r = cluster(g, 4, method=method, max_expansions=50)
        assert not r.optimal and r.status == "max_expansions"
        assert r.cost <= heur.cost + 1e-12
        assert r.lower_bound <= r.cost
    r = cluster(g, 4, method="exact", time_limit=1e-4)  # far less than N = 18 needs
    assert not r.optimal and r.status == "time_limit"
    assert r.lower_bound <= r.cost <= heur.cost + 1e-12


def test_trivial_k():
    g = uniform(5, 0)
    one = cluster(g, 1)
    assert one.optimal and np.all(one.labels == 0)
    assert one.cost == pytest.approx(g.sum())
    alln = cluster(g, 5)
    assert alln.optimal and alln.cost == 0 and list(alln.labels) == [0, 1, 2, 3, 4]


def test_in_class_difference_counts_ordered_pairs():
    g = np.array([[0, 1, 5], [1, 0, 7], [5, 7, 0]], dtype=float)
    assert in_class_difference(g, [0, 0, 1]) == 2.0
    assert in_class_difference(g, [0, 0, 0]) == 26.0
    assert mean_pairwise_difference(g, [0, 0, 0]) == 26.0 / 6
    assert np.isnan(mean_pairwise_difference(g, [0, 1, 2]))


@pytest.mark.parametrize(("gamma", "k", "message"), [
    (np.zeros((3, 2)), 2, "square"),
    (np.array([[0, 1], [2, 0.0]]), 1, "symmetric"),
    (np.array([[0, -1], [-1, 0.0]]), 1, "non-negative"),
    (np.array([[0, np.nan], [np.nan, 0.0]]), 1, "finite"),
    (np.array([[1, 1], [1, 0.0]]), 1, "zero diagonal"),
    (np.zeros((3, 3)), 0, r"K in \[1, 3\]"),
    (np.zeros((3, 3)), 4, r"K in \[1, 3\]"),
    (np.zeros((0, 0)), 1, "empty"),
])
def test_bad_input(gamma, k, message):
    with pytest.raises(ClusteringError, match=message):
        cluster(gamma, k)


def test_bad_method():
    with pytest.raises(ClusteringError, match="method"):
        cluster(np.zeros((3, 3)), 2, method="kmeans")


def test_knee_rule_and_undefined_w():
    assert knee([1, 2, 3, 4, 5, 6], [10, 6, 1, 0.8, 0.6, 0.5]) == 3
    assert knee([1, 2, 3], [5, 5, 5]) == 1
    assert knee([1, 2, 3, 4], [4, 1, 0.5, np.nan]) == 2
    e = elbow(uniform(5, 0), 5)
    assert np.isnan(e.w[-1]) and 1 <= e.chosen <= 4


def test_adjusted_rand_index():
    assert adjusted_rand_index([0, 0, 1, 1], [1, 1, 0, 0]) == 1.0
    assert adjusted_rand_index([0, 0, 1, 1], [0, 1, 0, 1]) < 0.01


def test_training_catalog_elbow_and_agreement_with_labels():
    areas = catalog_areas(load_catalog(shipped_catalog("training")), TipShape(), 1e6, seed=0)
    g = difference_matrix([a.area for a in areas])
    e = elbow(g, 8)
    assert e.chosen in (3, 4)
    three = e.clusterings[2]
    ari = adjusted_rand_index(three.labels, [a.label for a in areas])
    print(f"training areas: elbow K = {e.chosen}, K = 3 classes {three.labels.tolist()}, "
          f"adjusted Rand index against the geometry labels = {ari:.3f}")
    assert ari == 1.0
