"""Operating points where mutation testing (``make mutation``) found tests/metrics/test_operating.py
silent: labels of one class (an operating point needs none of the other), an acceptance of exactly
one pick, no rates at all, a NaN rate, a max_fpr above 1, and the refusals' words; and the name a
probability check gives in its refusal (pickeval.metrics._checks.probabilities)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pickeval.metrics._checks import probabilities
from pickeval.metrics.errors import MetricError
from pickeval.metrics.operating import (
    acceptance_thresholds,
    confusion_at,
    threshold_at_acceptance,
    threshold_at_fpr,
)

S = np.array([0.9, 0.8, 0.7, 0.6, 0.5])


@pytest.mark.parametrize("label", [0, 1])
def test_labels_of_one_class_have_an_operating_point(label: int) -> None:
    y = [label] * S.size
    point = confusion_at(y, S, 0.7)
    accepted = int(np.count_nonzero(S >= 0.7))
    assert (point.tp, point.fp) == ((accepted, 0) if label else (0, accepted))
    assert (point.fn, point.tn) == ((S.size - accepted, 0) if label else (0, S.size - accepted))
    at = threshold_at_acceptance(y, S, 0.4)
    assert at.threshold == 0.8 and at.tp + at.fp == 2


def test_an_acceptance_of_one_pick_is_the_highest_score() -> None:
    thresholds = acceptance_thresholds(S, np.array([0.0, 1 / S.size, 0.21, 1.0]))
    np.testing.assert_array_equal(thresholds, [np.inf, 0.9, 0.8, 0.5])


def test_no_rates_give_no_thresholds() -> None:
    out = acceptance_thresholds(S, np.array([], dtype=np.float64))
    assert out.shape == (0,)


def test_rates_outside_the_unit_interval_or_nan_are_refused_naming_the_first_five() -> None:
    with pytest.raises(MetricError, match=re.escape("got [nan]")):
        acceptance_thresholds(S, np.array([np.nan]))
    bad = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 1.5])
    with pytest.raises(MetricError) as err:
        acceptance_thresholds(S, bad)
    assert str(err.value) == "acceptance rates must lie in [0, 1], got [0.1, 0.2, 0.3, 0.4, 0.5]"


def test_a_max_fpr_above_one_is_refused() -> None:
    with pytest.raises(MetricError, match=re.escape("max_fpr must lie in [0, 1], got 1.5")):
        threshold_at_fpr([1, 0, 1, 0, 0], S, 1.5)


def test_a_nan_threshold_is_refused_word_for_word() -> None:
    with pytest.raises(MetricError) as err:
        confusion_at([1, 0, 1, 0, 0], S, float("nan"))
    assert str(err.value) == "threshold is NaN; pass a number (+inf accepts nothing, -inf accepts everything)"


def test_a_probability_refusal_names_y_prob() -> None:
    with pytest.raises(MetricError, match=r"^y_prob has values outside \[0, 1\]"):
        probabilities([0.5, 1.5], 2)
    with pytest.raises(MetricError, match=r"^y_prob contains"):
        probabilities([0.5, float("nan")], 2)
