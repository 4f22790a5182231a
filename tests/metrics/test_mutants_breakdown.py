"""The failure breakdown's inputs, pinned where mutation testing (``make mutation``) found them
unpinned: outcomes given as names (as the SQL views give them) must give the numbers that codes give,
unknown names and bad shapes are refused word for word, and the default replicate count is 1000."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pickeval.metrics import failure_breakdown
from pickeval.metrics.errors import MetricError
from pickeval.metrics.operating import acceptance_thresholds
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


def test_the_result_carries_its_grid_thresholds_realised_shares_and_counts() -> None:
    outcomes, model, baseline, groups = _picks(4)
    grid = [0.2, 0.5, 1.0]
    result = failure_breakdown(
        outcomes, model, baseline, groups=groups, acceptance=grid, n_replicates=20, seed=2, confidence=0.9
    )
    np.testing.assert_array_equal(result.acceptance, grid)
    np.testing.assert_array_equal(result.model_threshold, acceptance_thresholds(model, np.array(grid)))
    np.testing.assert_array_equal(result.baseline_threshold, acceptance_thresholds(baseline, np.array(grid)))
    for k in range(len(grid)):  # the share of picks each accepts, counted here
        assert result.model_acceptance[k] == np.mean(model >= result.model_threshold[k])
        assert result.baseline_acceptance[k] == np.mean(baseline >= result.baseline_threshold[k])
    assert result.confidence == 0.9
    assert result.n_groups == np.unique(groups).size == 100
    assert result.n_replicates == 20


def test_bad_scores_and_grids_are_refused_by_name() -> None:
    outcomes, model, baseline, groups = _picks(5, n=30)
    bad = model.copy()
    bad[3] = np.nan
    with pytest.raises(MetricError, match=r"^y_score contains NaN"):
        failure_breakdown(outcomes, bad, baseline, groups=groups)
    with pytest.raises(MetricError, match=r"^baseline_score contains NaN"):
        failure_breakdown(outcomes, model, bad, groups=groups)
    for grid in ([], [[0.2, 0.5]]):
        with pytest.raises(MetricError) as err:
            failure_breakdown(outcomes, model, baseline, groups=groups, acceptance=grid)
        assert str(err.value) == "acceptance must be a non-empty one-dimensional grid of rates in [0, 1]"
