"""The checks every metric makes of its arrays (``pickeval.metrics._checks``), each refusal word for
word and each conversion by value: the narrow test selection of their mutants (``make mutation``),
since every other metric test runs them too, but minutes apiece."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.metrics._checks import (
    binary_labels,
    confidence_level,
    finite_scores,
    group_codes,
    probabilities,
)
from pickeval.metrics.errors import MetricError


def refusal(call: object, *args: object, **kwargs: object) -> str:
    assert callable(call)
    with pytest.raises(MetricError) as refused:
        call(*args, **kwargs)
    return str(refused.value)


def test_labels_of_any_numeric_dtype_become_booleans() -> None:
    for given in ([1, 0, 1], [1.0, 0.0, 1.0], np.array([1, 0, 1], dtype=np.uint8), [True, False, True]):
        got = binary_labels(given)
        assert got.dtype == np.bool_
        np.testing.assert_array_equal(got, [True, False, True])


def test_boolean_labels_are_kept_as_they_are() -> None:
    y = np.array([False, True, True])
    np.testing.assert_array_equal(binary_labels(y), y)


def test_labels_of_one_class_are_refused_unless_asked_for() -> None:
    assert refusal(binary_labels, [1, 1]) == "y_true holds only successes (1); the metric needs both classes"
    assert (
        refusal(binary_labels, [0, 0, 0]) == "y_true holds only failures (0); the metric needs both classes"
    )
    assert (
        refusal(binary_labels, [False], name="won")
        == "won holds only failures (0); the metric needs both classes"
    )
    np.testing.assert_array_equal(binary_labels([1, 1], both_classes=False), [True, True])
    np.testing.assert_array_equal(binary_labels([0.0], both_classes=False), [False])


def test_each_label_refusal_names_the_argument_and_the_fix() -> None:
    assert refusal(binary_labels, [[0, 1], [1, 0]]) == (
        "y_true must be one-dimensional, got shape (2, 2); pass one label per pick"
    )
    assert refusal(binary_labels, [], name="labels") == (
        "labels is empty; pass at least one success and one failure"
    )
    assert refusal(binary_labels, ["a", "b"]) == "y_true must hold 0/1 or booleans, got dtype <U1"
    assert refusal(binary_labels, [0.0, np.nan, 1.0], name="y") == (
        "y contains NaN; drop the picks without a label"
    )
    # NaN among float32 labels too is named as NaN, not as a value other than 0 and 1
    assert refusal(binary_labels, np.array([0.0, np.nan, 1.0], dtype=np.float32)) == (
        "y_true contains NaN; drop the picks without a label"
    )
    assert refusal(binary_labels, [0, 1, 2, 3, 4, 5, 6]) == (
        "y_true must hold only 0 (failure) and 1 (success), found values [0, 1, 2, 3, 4]"
    )
    assert refusal(binary_labels, [1.0, 0.5]) == (
        "y_true must hold only 0 (failure) and 1 (success), found values [0.5, 1.0]"
    )


def test_scores_become_float64_and_finite_ones_pass() -> None:
    got = finite_scores([1, 2, 3], 3)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [1.0, 2.0, 3.0])


def test_each_score_refusal_names_the_argument_and_the_fix() -> None:
    assert refusal(finite_scores, [[0.1]], 1) == (
        "y_score must be one-dimensional, got shape (1, 1); pass one score per pick"
    )
    assert refusal(finite_scores, [0.1, 0.2], 3, name="s") == (
        "s has 2 values but y_true has 3; pass one score per pick"
    )
    assert refusal(finite_scores, [0.1, np.inf, np.nan], 3) == (
        "y_score contains NaN; drop or impute those picks first"
    )
    assert refusal(finite_scores, [0.1, -np.inf], 2, name="p") == (
        "p contains infinite values; drop or impute those picks first"
    )


def test_probabilities_may_touch_but_not_leave_zero_and_one() -> None:
    np.testing.assert_array_equal(probabilities([0.0, 1.0, 0.5], 3), [0.0, 1.0, 0.5])
    assert refusal(probabilities, [0.5, -0.25], 2) == (
        "y_prob has values outside [0, 1] (min -0.25, max 0.5); pass probabilities"
    )
    assert refusal(probabilities, [1.5, 0.25], 2, name="q") == (
        "q has values outside [0, 1] (min 0.25, max 1.5); pass probabilities"
    )
    assert refusal(probabilities, [0.5, np.nan], 2).startswith("y_prob contains NaN")


def test_group_labels_become_dense_codes_in_sorted_order() -> None:
    codes, n = group_codes(np.array(["s9", "s2", "s9", "s5"]), 4)
    assert n == 3
    assert codes.dtype == np.intp
    np.testing.assert_array_equal(codes, [2, 0, 2, 1])
    codes, n = group_codes([7, 7], 2)
    assert n == 1
    np.testing.assert_array_equal(codes, [0, 0])


def test_each_group_refusal_names_the_argument_and_the_fix() -> None:
    assert refusal(group_codes, [[1, 2]], 2) == (
        "groups must be one-dimensional, got shape (1, 2); pass one group id per pick"
    )
    assert refusal(group_codes, [1, 2], 3, name="scenes") == (
        "scenes has 2 values but y_true has 3; pass one group id per pick"
    )


@pytest.mark.parametrize("confidence", [0.0, 1.0, -0.5, 1.5])
def test_a_confidence_outside_zero_and_one_is_refused(confidence: float) -> None:
    assert refusal(confidence_level, confidence) == (
        f"confidence must lie strictly between 0 and 1, got {confidence}; e.g. confidence=0.95"
    )


def test_a_confidence_inside_is_returned_as_a_float() -> None:
    got = confidence_level(np.float32(0.5))  # type: ignore[arg-type]
    assert type(got) is float
    assert got == 0.5
    assert confidence_level(1e-9) == 1e-9
