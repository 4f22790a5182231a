"""Calibration, DeLong, slices and the scene draws where mutation testing (``make mutation``) found the
tests silent: one-class labels (calibration needs none of the other), one bin, empty upper bins and
one-pick bins (against scikit-learn), the documented defaults, log loss's clip at 1 - eps, the
intervals' clip to [-1, 1] and [0, 1], an infinite z where the difference has no variance, the fields
a result states, and the refusals naming their argument."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm  # type: ignore[import-untyped]  # scipy comes with scikit-learn, no stubs
from sklearn.calibration import calibration_curve as sk_calibration_curve

from pickeval.metrics.calibration import (
    brier_score_loss,
    calibration_curve,
    expected_calibration_error,
    log_loss,
)
from pickeval.metrics.delong import delong, delong_covariance, delong_test
from pickeval.metrics.errors import MetricError
from pickeval.metrics.resample import scene_resample_counts
from pickeval.metrics.slices import slice_metrics

EPS = float(np.finfo(np.float64).eps)


@pytest.mark.parametrize("label", [0, 1])
def test_calibration_of_one_class_labels(label: int) -> None:
    y = np.full(4, label)
    p = np.array([0.1, 0.3, 0.6, 0.8])
    assert brier_score_loss(y, p) == pytest.approx(np.mean((p - label) ** 2))
    observed = np.where(y == 1, p, 1.0 - p)
    assert log_loss(y, p) == pytest.approx(-np.mean(np.log(observed)))
    prob_true, _ = calibration_curve(y, p, n_bins=2)
    np.testing.assert_allclose(prob_true, [label, label])


def test_one_bin_and_empty_upper_bins_and_one_pick_bins_are_sklearns() -> None:
    rng = np.random.default_rng(3)
    p = np.r_[rng.uniform(0.0, 0.2, 30), 0.35, rng.uniform(0.4, 0.5, 10)]  # bin 3 of 10 holds one pick
    y = rng.random(p.size) < p + 0.2
    for n_bins in (1, 10):
        ours = calibration_curve(y, p, n_bins=n_bins)
        theirs = sk_calibration_curve(y, p, n_bins=n_bins, strategy="uniform")
        np.testing.assert_allclose(ours[0], theirs[0])
        np.testing.assert_allclose(ours[1], theirs[1])
    assert calibration_curve(y, p, n_bins=10)[0].size == 4  # bins 0, 1, 3 (one pick) and 4


def test_the_defaults_are_five_uniform_bins_and_ten_for_the_ece() -> None:
    rng = np.random.default_rng(4)
    p = rng.random(500)
    y = rng.random(500) < p**2
    default = calibration_curve(y, p)
    np.testing.assert_allclose(default[0], sk_calibration_curve(y, p, n_bins=5, strategy="uniform")[0])
    np.testing.assert_allclose(default[1], sk_calibration_curve(y, p, n_bins=5, strategy="uniform")[1])
    assert expected_calibration_error(y, p) == expected_calibration_error(y, p, n_bins=10)
    assert expected_calibration_error(y, p) != expected_calibration_error(y, p, n_bins=11)


def test_a_certain_right_prediction_costs_minus_log_of_one_minus_eps() -> None:
    assert log_loss([1, 0], [1.0, 0.0]) == -math.log(1.0 - EPS)
    assert log_loss([1], [0.0]) == -math.log(EPS)


def test_delong_results_state_their_confidence_and_class_counts() -> None:
    y = np.array([1, 1, 1, 0, 0, 0, 0, 1, 0])
    s1 = np.array([0.9, 0.8, 0.3, 0.4, 0.2, 0.1, 0.5, 0.7, 0.6])
    s2 = s1[::-1].copy()
    one = delong(y, s1, confidence=0.8)
    assert (one.confidence, one.n_positive, one.n_negative) == (0.8, 4, 5)
    assert delong_covariance(y, np.vstack([s1, s2])).n_negative == 5
    assert delong_test(y, s1, s2, confidence=0.8).confidence == 0.8


def _naive_half_width(y: np.ndarray, scores: np.ndarray, confidence: float, diff: bool) -> float:
    cov = delong_covariance(y, scores).covariance
    variance = cov[0, 0] + cov[1, 1] - 2 * cov[0, 1] if diff else cov[0, 0]
    return float(norm.ppf(0.5 + confidence / 2) * math.sqrt(variance))


def test_intervals_are_clipped_to_the_range_of_their_number() -> None:
    y = np.array([1, 1, 1, 0, 0, 0])
    good = np.array([0.9, 0.8, 0.4, 0.5, 0.2, 0.1])  # AUC 8/9
    bad = -good  # AUC 1/9
    one = delong(y, good)
    assert one.auc + _naive_half_width(y, np.vstack([good, bad]), 0.95, diff=False) > 1.0
    assert one.high == 1.0
    up = delong_test(y, good, bad)
    down = delong_test(y, bad, good)
    half = _naive_half_width(y, np.vstack([good, bad]), 0.95, diff=True)
    assert up.difference + half > 1.0 and down.difference - half < -1.0
    assert up.high == 1.0 and down.low == -1.0


def test_a_difference_without_variance_has_an_infinite_z() -> None:
    y = np.array([1, 1, 0, 0])
    perfect = np.array([4.0, 3.0, 2.0, 1.0])
    result = delong_test(y, perfect, -perfect)  # AUCs 1 and 0: every DeLong component constant
    assert result.difference == 1.0 and result.variance == 0.0
    assert result.z == math.inf and result.p_value == 0.0
    assert delong_test(y, -perfect, perfect).z == -math.inf


def test_a_nan_score_row_is_named_by_its_index() -> None:
    with pytest.raises(MetricError, match=r"^y_scores\[1\] contains"):
        delong_covariance([1, 0, 1], [[0.1, 0.2, 0.3], [0.1, float("nan"), 0.3]])


def test_a_slice_of_exactly_ten_of_each_class_gets_its_delong_interval() -> None:
    rng = np.random.default_rng(6)
    y = np.r_[np.ones(10), np.zeros(10), np.ones(9), np.zeros(12)].astype(int)
    s = rng.random(y.size) + 0.3 * y
    slices = np.r_[np.full(20, "a"), np.full(21, "b")]
    a, b = slice_metrics(y, s, slices, confidence=0.8)
    expected = delong(y[:20], s[:20], confidence=0.8)
    assert (a.auc, a.low, a.high) == (expected.auc, expected.low, expected.high)
    assert b.auc is None  # nine successes: too few by the default of ten
    ones = slice_metrics(np.ones(4, int), s[:4], np.array(["x"] * 4))
    assert ones[0].n_success == 4 and ones[0].auc is None


@pytest.mark.parametrize("name", ["min_positives", "min_negatives"])
def test_a_negative_minimum_is_refused_naming_it(name: str) -> None:
    with pytest.raises(MetricError, match=rf"^{name} must be >= 0, got -1$"):
        slice_metrics([1, 0], [0.5, 0.4], ["a", "a"], **{name: -1})


def test_one_scene_is_drawn_once_in_every_replicate() -> None:
    np.testing.assert_array_equal(scene_resample_counts(1, n_replicates=5, seed=0), np.ones((5, 1)))
