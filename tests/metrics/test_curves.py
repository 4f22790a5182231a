"""Curves on fixed grids with scene-bootstrap bands, checked against scikit-learn's curves."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.calibration import calibration_curve as sk_calibration_curve
from sklearn.metrics import precision_recall_curve as sk_pr_curve
from sklearn.metrics import roc_curve as sk_roc_curve

from pickeval.metrics.curves import CURVE_GRID, curve_bands, pr_at, reliability_band, roc_at
from tests.metrics._data import SEEDS, scenes, tied_scores

GRID = np.asarray(CURVE_GRID)


@pytest.mark.parametrize("seed", SEEDS)
def test_roc_at_the_grid_is_sklearns_step_curve(seed: int) -> None:
    y, s = tied_scores(seed)
    fpr, tpr, _ = sk_roc_curve(y, s)
    expected = [tpr[fpr <= f + 1e-12].max() for f in GRID]
    np.testing.assert_allclose(roc_at(y.astype(bool), s, GRID), expected)


@pytest.mark.parametrize("seed", SEEDS)
def test_pr_at_the_grid_is_sklearns_interpolated_precision(seed: int) -> None:
    y, s = tied_scores(seed)
    precision, recall, _ = sk_pr_curve(y, s)
    expected = [precision[recall >= r - 1e-12].max() for r in GRID]
    np.testing.assert_allclose(pr_at(y.astype(bool), s, GRID), expected)


def test_bands_hold_the_estimate_and_narrow_with_more_scenes() -> None:
    y, s1, _, groups = scenes(0)
    roc, pr = curve_bands(y, s1, groups=groups, n_replicates=200, seed=1)
    for band in (roc, pr):
        inside = (band.low <= band.estimate + 1e-9) & (band.estimate <= band.high + 1e-9)
        assert inside.mean() > 0.9  # percentile bands hold the estimate almost everywhere
    assert roc.estimate[0] <= roc.estimate[-1] == 1.0
    many_y, many_s, _, many_groups = scenes(0, n_groups=600)
    wide = np.nanmean(roc.high - roc.low)
    narrow_roc, _ = curve_bands(many_y, many_s, groups=many_groups, n_replicates=200, seed=1)
    assert np.nanmean(narrow_roc.high - narrow_roc.low) < wide


def test_the_same_seed_gives_the_same_band() -> None:
    y, s1, _, groups = scenes(2)
    first, _ = curve_bands(y, s1, groups=groups, n_replicates=50, seed=7)
    again, _ = curve_bands(y, s1, groups=groups, n_replicates=50, seed=7)
    np.testing.assert_array_equal(first.low, again.low)


def test_reliability_bins_are_sklearns_with_a_band() -> None:
    rng = np.random.default_rng(0)
    p = rng.random(800)
    y = rng.random(800) < p
    groups = np.repeat(np.arange(200), 4)
    band = reliability_band(y, p, groups=groups, n_replicates=200, seed=0)
    prob_true, prob_pred = sk_calibration_curve(y, p, n_bins=10, strategy="uniform")
    np.testing.assert_allclose(band.observed, prob_true)
    np.testing.assert_allclose(band.predicted, prob_pred)
    assert band.count.sum() == 800
    assert np.all(band.low <= band.observed + 1e-9) and np.all(band.observed <= band.high + 1e-9)
    with pytest.raises(ValueError, match="outside"):
        reliability_band(y, p + 1.0, groups=groups, n_replicates=10)
