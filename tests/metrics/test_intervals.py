"""Interval numbers checked against independent code: np.quantile, scipy's BCa, the draw distribution.

The bootstrap's own consistency tests (fast path equals generic path) cannot see a bug that both
paths share: a level of the percentile interval, the sign of BCa's acceleration, a group the draws
never reach. These tests compute each number a second way.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np
import pytest
from scipy import stats  # type: ignore[import-untyped]  # scipy comes with scikit-learn, no stubs
from sklearn import metrics as skm

from pickeval.metrics import scene_bootstrap, scene_bootstrap_auc, scene_resample_counts

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from pickeval.metrics.bootstrap import IntervalMethod


@pytest.mark.parametrize("n_groups", [2, 7, 33])
def test_every_group_is_drawn_once_per_replicate_on_average(n_groups: int) -> None:
    """Draw counts of one group are Binomial(G, 1/G): mean 1, none for a share (1 - 1/G)**G."""
    n_replicates = 4000
    counts = scene_resample_counts(n_groups, n_replicates=n_replicates, seed=17)
    mean_sd = np.sqrt((1.0 - 1.0 / n_groups) / n_replicates)
    np.testing.assert_allclose(counts.mean(axis=0), 1.0, rtol=0, atol=5 * mean_sd)
    p_absent = (1.0 - 1.0 / n_groups) ** n_groups
    absent_sd = np.sqrt(p_absent * (1 - p_absent) / n_replicates)
    np.testing.assert_allclose((counts == 0).mean(axis=0), p_absent, rtol=0, atol=5 * absent_sd)
    assert counts[:, -1].max() >= 2  # the last group too can be drawn more than once


def _skewed(seed: int, n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A right-skewed value and a weight per pick: their weighted mean has a clearly non-zero acceleration."""
    rng = np.random.default_rng(seed)
    return rng.exponential(size=n), rng.random(n)


def _weighted_mean(values: NDArray[np.generic], weights: NDArray[np.generic], axis: int = -1) -> float:
    v, w = np.asarray(values, dtype=np.float64), np.asarray(weights, dtype=np.float64)
    return np.sum(v * w, axis=axis) / np.sum(w, axis=axis)  # type: ignore[no-any-return]


@pytest.mark.parametrize("confidence", [0.95, 0.9])
def test_percentile_interval_is_the_quantiles_of_the_replicates(confidence: float) -> None:
    values, weights = _skewed(0, 60)
    groups = np.arange(60) // 2
    alpha = 1.0 - confidence
    generic = scene_bootstrap(
        _weighted_mean, values, weights, groups=groups, n_replicates=500, seed=3, confidence=confidence
    )
    expected = np.quantile(generic.replicates, [alpha / 2, 1 - alpha / 2])
    assert (generic.low, generic.high) == pytest.approx(tuple(expected), abs=1e-15)
    y = values > 0.8
    fast = scene_bootstrap_auc(y, weights, groups=groups, n_replicates=500, seed=3, confidence=confidence)
    expected = np.quantile(fast.replicates, [alpha / 2, 1 - alpha / 2])
    assert (fast.low, fast.high) == pytest.approx(tuple(expected), abs=1e-15)


def _scipy_bca(
    statistic: object,
    data: tuple[NDArray[np.generic], ...],
    replicates: NDArray[np.float64],
    confidence: float,
) -> tuple[float, float]:
    """scipy's BCa interval on our replicates (n_resamples=0 reuses a given bootstrap distribution)."""
    result = stats.bootstrap(
        data,
        statistic,
        paired=True,
        vectorized=False,
        n_resamples=0,
        method="BCa",
        confidence_level=confidence,
        bootstrap_result=SimpleNamespace(bootstrap_distribution=replicates),
    )
    return float(result.confidence_interval.low), float(result.confidence_interval.high)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("confidence", [0.95, 0.8])
def test_bca_matches_scipy_on_the_same_replicates(seed: int, confidence: float) -> None:
    """One pick per scene: the scene bootstrap is scipy's bootstrap and its jackknife is delete-one."""
    values, weights = _skewed(seed, 40)
    ours = scene_bootstrap(
        _weighted_mean,
        values,
        weights,
        groups=np.arange(40),
        n_replicates=2000,
        seed=seed,
        method="bca",
        confidence=confidence,
    )
    expected = _scipy_bca(_weighted_mean, (values, weights), ours.replicates, confidence)
    assert (ours.low, ours.high) == pytest.approx(expected, rel=0, abs=1e-12)
    # The skew moves BCa off the percentile interval: a test of the levels, not of a no-op.
    percentile = np.quantile(ours.replicates, [(1 - confidence) / 2, (1 + confidence) / 2])
    assert ours.high - percentile[1] > 0.01


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_auc_bca_matches_scipy_on_the_same_replicates(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 50
    y = rng.random(n) < 0.3
    scores = rng.normal(size=n) + 1.2 * y
    ours = scene_bootstrap_auc(y, scores, groups=np.arange(n), n_replicates=2000, seed=seed, method="bca")

    def auc(labels: NDArray[np.generic], s: NDArray[np.generic]) -> float:
        # Rounded, on both sides: sklearn's AUC and ours differ in the last bit, and a replicate that
        # ties the estimate counts one half in the bias correction.
        return round(float(skm.roc_auc_score(labels, s)), 12) if 0 < np.sum(labels) < labels.size else np.nan

    assert np.isfinite(ours.replicates).all()
    expected = _scipy_bca(auc, (y, scores), np.round(ours.replicates, 12), 0.95)
    assert (ours.low, ours.high) == pytest.approx(expected, rel=0, abs=1e-11)


@pytest.mark.slow
def test_coverage_tells_a_95_from_a_90_percent_interval() -> None:
    """1,000 data sets of 80 scenes whose picks share a scene effect; the true AUC is known.

    With 1,000 data sets the coverage's standard error is 0.007 at 95 % and 0.0095 at 90 %, so the
    bands below (0.925 between them) are each more than 2.5 standard errors from either nominal
    level: a 90 % interval labelled 95 % fails, and so does one of the wrong width at 90 %.
    """
    rng = np.random.default_rng(2024)
    shift, scene_sd, pick_sd = 0.8, 1.0, 1.0
    true_auc = stats.norm.cdf(shift / np.sqrt(2 * (scene_sd**2 + pick_sd**2)))
    methods: tuple[IntervalMethod, ...] = ("percentile", "bca")
    covered = {(m, c): 0 for m in methods for c in (0.95, 0.9)}
    n_sets = 1000
    for k in range(n_sets):
        sizes = rng.integers(4, 20, size=80)
        groups = np.repeat(np.arange(80), sizes)
        y = rng.random(groups.size) < 0.5
        scores = rng.normal(0, scene_sd, 80)[groups] + shift * y + rng.normal(0, pick_sd, groups.size)
        for method, confidence in covered:
            result = scene_bootstrap_auc(
                y,
                scores,
                groups=groups,
                n_replicates=250,
                seed=k,
                method=method,
                confidence=confidence,
                n_threads=1,
            )
            covered[method, confidence] += result.low <= true_auc <= result.high
    for method in methods:
        at_95, at_90 = covered[method, 0.95] / n_sets, covered[method, 0.9] / n_sets
        assert 0.925 <= at_95 <= 0.975, (method, at_95)
        assert 0.87 <= at_90 < 0.925, (method, at_90)
