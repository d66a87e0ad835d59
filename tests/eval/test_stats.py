"""IQM, stratified bootstrap and probability of improvement against direct computations."""

import itertools
import math

import numpy as np
import pytest
from scipy import stats as sps

from eval.stats import bootstrap_ci, iqm, mean_ci, median_iqr, normalised_ranks, probability_of_improvement


def test_iqm_matches_scipy_trim_mean():
    rng = np.random.default_rng(0)
    for n in (1, 3, 4, 7, 10, 41):
        x = rng.standard_normal(n)
        assert iqm(x) == pytest.approx(sps.trim_mean(x, 0.25))
    assert iqm([1.0, 2.0, 3.0, math.inf]) == 2.5  # one failure in four is trimmed away
    assert math.isinf(iqm([1.0, math.inf, math.inf, math.inf]))
    np.testing.assert_allclose(iqm(np.arange(12.0).reshape(3, 4), axis=1), [1.5, 5.5, 9.5])


def test_median_iqr_and_mean_ci():
    assert median_iqr([1.0, 2.0, 3.0, 4.0, 5.0]) == (3.0, 2.0, 4.0)
    med, q25, q75 = median_iqr([1.0, 2.0, math.inf, math.inf])
    assert q25 == 1.0 and math.isinf(q75)
    mean, half = mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(sps.t.ppf(0.975, 2) * 1.0 / math.sqrt(3))
    assert mean_ci([4.0]) == (4.0, 0.0)


def test_stratified_bootstrap():
    rng = np.random.default_rng(1)
    strata = [rng.normal(0, 1, 10), rng.normal(5, 1, 6)]
    est, low, high = bootstrap_ci(strata, seed=3)
    assert est == pytest.approx(iqm(np.concatenate(strata))) and low < est < high
    assert bootstrap_ci(strata, seed=3) == (est, low, high)  # seeded
    # stratification: constant strata can only be resampled into themselves
    assert bootstrap_ci([np.zeros(5), np.ones(3)], aggregate=lambda x, axis: x.mean(axis=axis))[1:] == (0.375, 0.375)
    # the CI narrows with more runs
    wide = bootstrap_ci([rng.normal(0, 1, 8)])
    narrow = bootstrap_ci([rng.normal(0, 1, 800)])
    assert narrow[2] - narrow[1] < (wide[2] - wide[1]) / 3


def test_probability_of_improvement_equals_pair_counting():
    rng = np.random.default_rng(2)
    x = [rng.normal(0, 1, 5), np.array([1.0, 2.0, 2.0, math.inf])]
    y = [rng.normal(0.5, 1, 7), np.array([2.0, 3.0, math.inf])]

    def pairs(a, b):  # P(a < b) + P(a = b) / 2 by brute force
        return np.mean([(u < v) + 0.5 * (u == v) for u, v in itertools.product(a, b)])

    est, low, high = probability_of_improvement(x, y, seed=0)
    assert est == pytest.approx(np.mean([pairs(a, b) for a, b in zip(x, y)]))
    assert 0 <= low <= est <= high <= 1
    assert probability_of_improvement([np.zeros(4)], [np.ones(4)]) == (1.0, 1.0, 1.0)
    assert probability_of_improvement([np.ones(4)], [np.ones(4)])[0] == 0.5
    with pytest.raises(ValueError):
        probability_of_improvement([np.ones(2)], [])


def test_normalised_ranks_count_the_better_runs():
    rng = np.random.default_rng(4)
    groups = [rng.integers(0, 4, 5).astype(float), np.r_[rng.integers(0, 4, 3), math.inf, math.inf], [1.0]]
    pooled = np.concatenate(groups)
    out = normalised_ranks(groups)
    assert [len(g) for g in out] == [5, 5, 1]
    for values, got in zip(groups, out):
        for v, score in zip(values, got):    # fraction of the other runs that are better, ties one half
            better = sum(p < v for p in pooled) + 0.5 * (sum(p == v for p in pooled) - 1)
            assert score == pytest.approx(better / (len(pooled) - 1))
    assert [g.tolist() for g in normalised_ranks([[3.0]])] == [[0.0]]
    with pytest.raises(ValueError, match="NaN"):
        normalised_ranks([[1.0, math.nan]])
