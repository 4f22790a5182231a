"""Curves on small hand-made inputs where scikit-learn drops (or keeps) points, pinned where mutation
testing (``make mutation``) found the random inputs of tests/metrics/test_ranking.py never have
collinear ROC points or vertical PR segments; and the paired test's refusal naming its score."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn import metrics as skm

from pickeval.metrics import precision_recall_curve, roc_curve
from pickeval.metrics.delong import delong_test
from pickeval.metrics.errors import MetricError

CASES = [
    ([1, 0, 0], [3.0, 2.0, 1.0]),  # three thresholds, the middle point collinear / a vertical segment
    ([1, 0, 1], [3.0, 2.0, 1.0]),  # recall changes after the middle point: it stays
    ([1, 1, 0, 0, 0, 1, 0, 1], [8.0, 7.0, 6.0, 5.0, 4.0, 3.0, 2.0, 1.0]),
    ([1, 0, 0, 1, 1, 0], [5.0, 4.0, 4.0, 3.0, 2.0, 2.0]),  # ties
]


@pytest.mark.parametrize(("y", "s"), CASES)
def test_the_default_roc_curve_drops_collinear_points_as_sklearn_does(y: list[int], s: list[float]) -> None:
    fpr, tpr, thresholds = roc_curve(y, s)
    sk_fpr, sk_tpr, sk_thresholds = skm.roc_curve(y, s)
    np.testing.assert_array_equal(fpr, sk_fpr)
    np.testing.assert_array_equal(tpr, sk_tpr)
    np.testing.assert_array_equal(thresholds, sk_thresholds)


@pytest.mark.parametrize("drop", [False, True])
@pytest.mark.parametrize(("y", "s"), CASES)
def test_the_precision_recall_curve_keeps_or_drops_as_sklearn_does(
    y: list[int], s: list[float], drop: bool
) -> None:
    ours = precision_recall_curve(y, s, drop_intermediate=drop)
    theirs = skm.precision_recall_curve(y, s, drop_intermediate=drop)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_array_equal(a, b)
    if not drop:  # the default keeps every point, as sklearn's default does
        for a, b in zip(precision_recall_curve(y, s), skm.precision_recall_curve(y, s), strict=True):
            np.testing.assert_array_equal(a, b)


def test_the_paired_test_names_the_score_it_refuses() -> None:
    y = [0, 1, 0, 1]
    with pytest.raises(MetricError, match=r"^y_score1 contains NaN"):
        delong_test(y, [0.1, float("nan"), 0.3, 0.4], [0.1, 0.2, 0.3, 0.4])
    with pytest.raises(MetricError, match=r"^y_score2 has 3 values"):
        delong_test(y, [0.1, 0.2, 0.3, 0.4], [0.1, 0.2, 0.3])
