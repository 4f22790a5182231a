from __future__ import annotations

import math

import numpy as np
import pytest
from sklearn import metrics as skm

from pickeval.metrics import confusion_at, threshold_at_acceptance, threshold_at_fpr, threshold_youden

from ._data import SEEDS, constant_scores, tied_scores


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("threshold", [-math.inf, 0.0, 0.3, 0.5, 0.55, 1.0, math.inf])
def test_confusion_matches_sklearn(seed: int, threshold: float) -> None:
    y, s = tied_scores(seed)
    point = confusion_at(y, s, threshold)
    tn, fp, fn, tp = skm.confusion_matrix(y, (s >= threshold).astype(int), labels=[0, 1]).ravel()
    assert (point.tp, point.fp, point.tn, point.fn) == (tp, fp, tn, fn)
    assert point.acceptance == pytest.approx((tp + fp) / y.size)
    assert point.tpr == pytest.approx(tp / (tp + fn))
    assert point.fpr == pytest.approx(fp / (fp + tn))
    if tp + fp:
        assert point.precision == pytest.approx(skm.precision_score(y, s >= threshold))
    else:
        assert math.isnan(point.precision)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("rate", [0.0, 0.1, 0.25, 0.3, 0.5, 0.9, 1.0])
def test_acceptance_is_met_with_the_highest_threshold(seed: int, rate: float) -> None:
    y, s = tied_scores(seed)
    point = threshold_at_acceptance(y, s, rate)
    assert point.acceptance >= rate - 1e-12
    # Any higher score as threshold would accept less than asked: the threshold is the highest possible.
    higher = s[s > point.threshold]
    if higher.size:
        assert np.mean(s >= higher.min()) < rate
    if rate == 0.0:
        assert point.threshold == math.inf
        assert point.tp + point.fp == 0


def test_acceptance_without_ties_is_exact_and_ties_are_accepted_together() -> None:
    s = np.arange(10.0)
    y = np.array([0, 1] * 5)
    assert threshold_at_acceptance(y, s, 0.3).threshold == 7.0  # 0.3 * 10 is 3.0000000000000004
    assert threshold_at_acceptance(y, s, 0.3).acceptance == 0.3
    tied = np.array([0.9, 0.5, 0.5, 0.5, 0.1])
    point = threshold_at_acceptance([1, 0, 1, 0, 1], tied, 0.4)
    assert (point.threshold, point.acceptance) == (0.5, 0.8)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("max_fpr", [0.0, 0.05, 0.2, 0.5, 1.0])
def test_threshold_at_fpr_is_the_best_allowed_roc_point(seed: int, max_fpr: float) -> None:
    y, s = tied_scores(seed)
    point = threshold_at_fpr(y, s, max_fpr)
    fpr, tpr, thresholds = skm.roc_curve(y, s, drop_intermediate=False)
    allowed = fpr <= max_fpr
    assert point.fpr <= max_fpr
    assert point.tpr == pytest.approx(tpr[allowed].max())
    assert point.threshold == thresholds[allowed][np.argmax(tpr[allowed])]


@pytest.mark.parametrize("seed", SEEDS)
def test_youden_maximises_tpr_minus_fpr(seed: int) -> None:
    y, s = tied_scores(seed)
    point = threshold_youden(y, s)
    fpr, tpr, thresholds = skm.roc_curve(y, s, drop_intermediate=False)
    assert point.tpr - point.fpr == pytest.approx(np.max(tpr - fpr))
    assert point.threshold == thresholds[np.argmax(tpr - fpr)]


def test_constant_scores_accept_everything_or_nothing() -> None:
    y, s = constant_scores(0)
    assert threshold_at_acceptance(y, s, 0.2).acceptance == 1.0
    assert threshold_youden(y, s).threshold == 0.5


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="acceptance rates must lie in"):
        threshold_at_acceptance([0, 1], [0.1, 0.2], 1.5)
    with pytest.raises(ValueError, match="max_fpr"):
        threshold_at_fpr([0, 1], [0.1, 0.2], -0.1)
    with pytest.raises(ValueError, match="threshold is NaN"):
        confusion_at([0, 1], [0.1, 0.2], math.nan)
