"""Curves and their bands where mutation testing (``make mutation``) found the tests of
tests/metrics/test_curves.py silent: a class absent or present once, an empty input, the band's
percentile levels (checked against np.nanquantile over replicates drawn and read here with
scikit-learn), the documented default replicate count, probabilities of exactly 0 and 1, empty and
one-pick bins."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from sklearn.metrics import precision_recall_curve as sk_pr_curve
from sklearn.metrics import roc_curve as sk_roc_curve

from pickeval.metrics._checks import group_codes
from pickeval.metrics.curves import CURVE_GRID, curve_bands, pr_at, reliability_band, roc_at
from pickeval.metrics.resample import scene_resample_counts
from tests.metrics._data import scenes

GRID = np.asarray(CURVE_GRID)


def _sk_roc(y: np.ndarray, s: np.ndarray) -> np.ndarray:
    if y.all() or not y.any():
        return np.full(GRID.size, np.nan)
    fpr, tpr, _ = sk_roc_curve(y, s, drop_intermediate=False)  # every vertex: the step curve read at f
    return np.array([tpr[fpr <= f + 1e-12].max() for f in GRID])


def _sk_pr(y: np.ndarray, s: np.ndarray) -> np.ndarray:
    if not y.any():
        return np.full(GRID.size, np.nan)
    precision, recall, _ = sk_pr_curve(y, s)
    return np.array([precision[recall >= r - 1e-12].max() for r in GRID])


@pytest.mark.parametrize("labels", [[True, True, True], [False, False, False]])
def test_a_curve_without_both_classes_is_nan_at_every_grid_point(labels: list[bool]) -> None:
    y = np.array(labels, dtype=bool)
    s = np.linspace(0.0, 1.0, y.size)
    roc = roc_at(y, s, GRID)
    assert roc.shape == GRID.shape and roc.dtype == np.float64 and np.isnan(roc).all()
    pr = pr_at(y, s, GRID)
    if y.any():  # precision-recall needs only successes
        np.testing.assert_allclose(pr, np.ones(GRID.size))
    else:
        assert pr.shape == GRID.shape and pr.dtype == np.float64 and np.isnan(pr).all()


@pytest.mark.parametrize(
    "labels",
    [
        [True, False, False, False],  # one success, first
        [False, True, False, False],  # one success, second
        [True, True, False, True],  # one failure
        [False, True, True],  # one failure, first
    ],
)
def test_one_success_or_one_failure_gives_sklearns_curves(labels: list[bool]) -> None:
    y = np.array(labels)
    s = np.array([0.9, 0.7, 0.4, 0.2][: y.size])
    np.testing.assert_allclose(roc_at(y, s, GRID), _sk_roc(y, s))
    np.testing.assert_allclose(pr_at(y, s, GRID), _sk_pr(y, s))


def test_the_bands_are_the_percentiles_of_the_replicate_curves() -> None:
    y, s, _, groups = scenes(3, n_groups=40)
    y = y.astype(bool)
    n_rep, confidence = 120, 0.9
    roc, pr = curve_bands(y, s, groups=groups, n_replicates=n_rep, seed=11, confidence=confidence)
    codes, n_groups = group_codes(groups, y.size)
    counts = scene_resample_counts(n_groups, n_replicates=n_rep, seed=11)
    rocs, prs = [], []
    for row in counts:
        times = row[codes]  # each pick as often as its scene was drawn
        ry, rs = np.repeat(y, times), np.repeat(s, times)
        rocs.append(_sk_roc(ry, rs))
        prs.append(_sk_pr(ry, rs))
    for band, reps, estimate in ((roc, rocs, _sk_roc(y, s)), (pr, prs, _sk_pr(y, s))):
        np.testing.assert_array_equal(band.grid, GRID)
        np.testing.assert_allclose(band.estimate, estimate)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            np.testing.assert_allclose(band.low, np.nanquantile(reps, 0.05, axis=0))
            np.testing.assert_allclose(band.high, np.nanquantile(reps, 0.95, axis=0))


def test_the_default_replicate_count_is_1000() -> None:
    y, s, _, groups = scenes(4, n_groups=15)
    default_roc, _ = curve_bands(y, s, groups=groups, seed=5)
    thousand_roc, _ = curve_bands(y, s, groups=groups, seed=5, n_replicates=1000)
    np.testing.assert_array_equal(default_roc.low, thousand_roc.low)
    np.testing.assert_array_equal(default_roc.high, thousand_roc.high)
    # Many scenes a bin, so that neighbouring replicate rates differ and one replicate more moves the band.
    rng = np.random.default_rng(5)
    p = rng.random(900)
    y = rng.random(900) < p
    groups = np.arange(900) // 2
    default_rel = reliability_band(y, p, groups=groups, seed=5)
    thousand_rel = reliability_band(y, p, groups=groups, seed=5, n_replicates=1000)
    one_more = reliability_band(y, p, groups=groups, seed=5, n_replicates=1001)
    assert not np.array_equal(one_more.low, thousand_rel.low) or not np.array_equal(
        one_more.high, thousand_rel.high
    )
    np.testing.assert_array_equal(default_rel.low, thousand_rel.low)
    np.testing.assert_array_equal(default_rel.high, thousand_rel.high)


def _naive_reliability(
    y: np.ndarray, p: np.ndarray, groups: np.ndarray, n_rep: int, seed: int, confidence: float
) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Bins, counts, observed rates and percentile band by a loop over bins and replicates."""
    edges = np.linspace(0.0, 1.0, 11)
    ids = np.array([min(int(np.sum(v >= edges[1:-1])), 9) for v in p])
    bins = sorted(set(ids.tolist()))
    codes, n_groups = group_codes(groups, y.size)
    draws = scene_resample_counts(n_groups, n_replicates=n_rep, seed=seed)
    reps = np.full((n_rep, len(bins)), np.nan)
    for r, row in enumerate(draws):
        weight = row[codes].astype(float)
        for j, b in enumerate(bins):
            inside = ids == b
            if weight[inside].sum() > 0:
                reps[r, j] = (weight[inside] * y[inside]).sum() / weight[inside].sum()
    counts = np.array([np.sum(ids == b) for b in bins])
    observed = np.array([y[ids == b].mean() for b in bins])
    tail = (1.0 - confidence) / 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        low, high = np.nanquantile(reps, tail, axis=0), np.nanquantile(reps, 1.0 - tail, axis=0)
    return bins, counts, observed, low, high


def test_reliability_keeps_one_pick_bins_drops_empty_ones_and_reads_its_band_from_the_replicates() -> None:
    rng = np.random.default_rng(8)
    # Bins 0-4 only (the upper half empty, the last group's last bin too), bin 3 holds one pick,
    # probabilities of exactly 0 are allowed, and every label a success is allowed.
    p = np.r_[0.0, rng.uniform(0.0, 0.3, 60), 0.35, rng.uniform(0.4, 0.5, 20)]
    groups = np.repeat(np.arange(p.size // 2 + 1), 2)[: p.size]
    y = rng.random(p.size) < p + 0.3
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an empty replicate bin is NaN, without a RuntimeWarning
        band = reliability_band(y, p, groups=groups, n_replicates=150, seed=2, confidence=0.8)
    bins, counts, observed, low, high = _naive_reliability(y, p, groups, 150, 2, 0.8)
    assert band.bins.tolist() == bins == [0, 1, 2, 3, 4]
    assert band.bins.dtype == np.intp and band.count.dtype == np.int64
    np.testing.assert_array_equal(band.count, counts)
    assert band.count[3] == 1
    np.testing.assert_allclose(band.observed, observed)
    np.testing.assert_allclose(band.low, low)
    np.testing.assert_allclose(band.high, high)
    again = reliability_band(y, p, groups=groups, n_replicates=150, seed=2, confidence=0.8)
    np.testing.assert_array_equal(again.low, band.low)
    all_successes = reliability_band(np.ones(p.size, bool), p, groups=groups, n_replicates=20, seed=0)
    np.testing.assert_array_equal(all_successes.observed, np.ones(5))


def test_reliability_accepts_a_probability_of_exactly_one() -> None:
    p = np.array([1.0, 0.95, 0.25, 0.15])
    band = reliability_band([1, 1, 0, 1], p, groups=[0, 1, 2, 3], n_replicates=20, seed=0)
    assert band.bins.tolist() == [1, 2, 9]
    np.testing.assert_allclose(band.observed, [1.0, 0.0, 1.0])
    np.testing.assert_allclose(band.predicted, [0.15, 0.25, 0.975])
