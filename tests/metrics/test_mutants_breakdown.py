"""The failure breakdown's inputs, pinned where mutation testing (``make mutation``) found them
unpinned: outcomes given as names (as the SQL views give them) must give the numbers that codes give,
unknown names and bad shapes are refused word for word, and the default replicate count is 1000."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pickeval.metrics import failure_breakdown
from pickeval.metrics.errors import MetricError
from pickeval.schemas.outcomes import OUTCOME_NAMES, Outcome


def _picks(seed: int, n: int = 300) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    codes = np.array([o.value for o in Outcome])
    outcomes = rng.choice(codes, size=n, p=[0.7] + [0.3 / (codes.size - 1)] * (codes.size - 1))
    model = rng.normal(size=n) + (outcomes == Outcome.SUCCESS.value)
    baseline = rng.normal(size=n)
    groups = np.repeat(np.arange(n // 3), 3)
    return outcomes, model, baseline, groups


def _fields(result: object) -> list[object]:
    out: list[object] = []
    for value in dataclasses.astuple(result):  # type: ignore[call-overload]
        out += list(value) if isinstance(value, tuple) else [value]
    return out


def test_outcome_names_give_the_numbers_outcome_codes_give() -> None:
    outcomes, model, baseline, groups = _picks(3)
    names = np.array([Outcome(c).code_name for c in outcomes])
    by_code = failure_breakdown(outcomes, model, baseline, groups=groups, n_replicates=30, seed=5)
    by_name = failure_breakdown(names, model, baseline, groups=groups, n_replicates=30, seed=5)
    by_list = failure_breakdown(names.tolist(), model, baseline, groups=groups, n_replicates=30, seed=5)
    for ours in (by_name, by_list):
        for a, b in zip(_fields(ours), _fields(by_code), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_unknown_outcome_names_are_refused_listing_five_of_them() -> None:
    _, model, baseline, groups = _picks(1, n=9)
    names = [
        "success",
        "bogus-a",
        "bogus-b",
        "bogus-c",
        "bogus-d",
        "bogus-e",
        "bogus-f",
        "success",
        "amnesty",
    ]
    with pytest.raises(MetricError) as err:
        failure_breakdown(names, model, baseline, groups=groups[:9], n_replicates=2)
    assert str(err.value) == (
        "outcomes holds unknown names ['bogus-a', 'bogus-b', 'bogus-c', 'bogus-d', 'bogus-e']; "
        f"valid names are {list(OUTCOME_NAMES)}"
    )


def test_outcomes_of_another_shape_are_refused() -> None:
    _, model, baseline, groups = _picks(1, n=6)
    with pytest.raises(MetricError, match=r"^outcomes must be a one-dimensional array of Outcome codes"):
        failure_breakdown(np.zeros((2, 3), dtype=int), model, baseline, groups=groups)


def test_the_default_is_a_thousand_replicates() -> None:
    outcomes, model, baseline, groups = _picks(2, n=60)
    assert failure_breakdown(outcomes, model, baseline, groups=groups, seed=1).n_replicates == 1000
