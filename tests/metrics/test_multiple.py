"""Holm's step-down correction against values computed by hand and R's documented examples."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.metrics.multiple import holm_adjust, holm_reject


def test_four_p_values_adjusted_by_hand() -> None:
    # sorted: 4 x 0.001, 3 x 0.01, 2 x 0.03, 1 x 0.5 (MultipleTesting.jl's documented example)
    np.testing.assert_allclose(holm_adjust([0.001, 0.01, 0.03, 0.5]), [0.004, 0.03, 0.06, 0.5], atol=1e-15)
    # six comparisons of which four are passed: 6, 5, 4, 3 times; 1.5 capped at 1
    np.testing.assert_allclose(
        holm_adjust([0.001, 0.01, 0.03, 0.5], n_tests=6), [0.006, 0.05, 0.12, 1.0], atol=1e-15
    )


def test_the_order_given_is_kept_and_adjusted_values_never_decrease_when_sorted() -> None:
    # sorted 0.01 (x3 = 0.03), 0.015 (x2 = 0.03), 0.04 (x1): the step-down keeps the running maximum
    adjusted = holm_adjust([0.04, 0.01, 0.015])
    np.testing.assert_allclose(adjusted, [0.04, 0.03, 0.03], atol=1e-15)
    # 0.02 x 3 = 0.06 comes before 0.021 x 2 = 0.042: the second takes the first's 0.06
    np.testing.assert_allclose(holm_adjust([0.021, 0.02, 0.9]), [0.06, 0.06, 0.9], atol=1e-15)


def test_rejections_at_a_level() -> None:
    # alpha 0.05 over three: 0.01 <= 0.05/3 rejected, then 0.03 > 0.05/2 stops the procedure
    assert holm_reject([0.01, 0.03, 0.04]).tolist() == [True, False, False]
    # where Bonferroni (0.05/3 each) rejects one, Holm rejects all three
    assert holm_reject([0.01, 0.02, 0.04]).tolist() == [True, True, True]
    assert holm_reject([0.98]).tolist() == [False]
    assert holm_reject([0.049]).tolist() == [True]  # one comparison: no correction


def test_one_p_value_and_none() -> None:
    assert holm_adjust([0.3]).tolist() == [0.3]
    assert holm_adjust([]).size == 0


@pytest.mark.parametrize(
    ("values", "kwargs", "match"),
    [
        ([0.2, float("nan")], {}, r"\[0, 1\]"),
        ([1.2], {}, r"\[0, 1\]"),
        ([[0.1]], {}, "one-dimensional"),
        ([0.1, 0.2], {"n_tests": 1}, "smaller than"),
    ],
)
def test_bad_p_values_are_refused(values: object, kwargs: dict[str, int], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        holm_adjust(values, **kwargs)  # type: ignore[arg-type]


def test_a_bad_level_is_refused() -> None:
    with pytest.raises(ValueError, match="alpha"):
        holm_reject([0.1], alpha=0.0)
