"""Holm's correction at its edges, pinned where mutation testing (``make mutation``) found them
unpinned: p-values of exactly 0 and 1, an adjusted p-value exactly at alpha, untested comparisons
counted through ``holm_reject``, and the refusals word for word."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.metrics.errors import MetricError
from pickeval.metrics.multiple import holm_adjust, holm_reject


def test_p_values_of_exactly_zero_and_one_are_valid() -> None:
    np.testing.assert_array_equal(holm_adjust([1.0, 0.0]), [1.0, 0.0])


@pytest.mark.parametrize("bad", [[-0.01], [1.01], [float("nan")]])
def test_p_values_outside_the_unit_interval_are_refused(bad: list[float]) -> None:
    with pytest.raises(MetricError) as err:
        holm_adjust(bad)
    assert str(err.value) == "p_values must lie in [0, 1] (drop the comparisons without a p-value first)"


def test_an_adjusted_p_value_at_alpha_is_rejected() -> None:
    assert holm_reject([0.025, 0.5], alpha=0.05).tolist() == [True, False]  # 2 x 0.025 = alpha


def test_holm_reject_counts_the_comparisons_not_passed() -> None:
    assert holm_reject([0.02]).tolist() == [True]
    assert holm_reject([0.02], n_tests=3).tolist() == [False]  # 3 x 0.02 > 0.05


@pytest.mark.parametrize("alpha", [0.0, 1.0, float("inf")])
def test_alpha_must_lie_strictly_between_zero_and_one(alpha: float) -> None:
    with pytest.raises(MetricError, match=r"^alpha must lie in \(0, 1\)"):
        holm_reject([0.01], alpha=alpha)
