from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.metrics import breakdown as breakdown_module
from pickeval.metrics import failure_breakdown, scene_resample_counts
from pickeval.metrics._checks import group_codes
from pickeval.metrics.breakdown import _product_dtype
from pickeval.schemas.outcomes import FAILURE_CODES, OUTCOME_NAMES, Outcome

if TYPE_CHECKING:
    from numpy.typing import NDArray


def _picks(
    seed: int,
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    rng = np.random.default_rng(seed)
    groups = np.repeat(np.arange(70), rng.integers(1, 12, 70))
    n = groups.size
    outcomes = rng.choice(len(OUTCOME_NAMES), size=n, p=[0.6, 0.1, 0.08, 0.04, 0.06, 0.1, 0.02])
    failed = outcomes != Outcome.SUCCESS
    model = np.round(rng.normal(size=n) - 1.0 * failed - 0.8 * (outcomes == Outcome.MISPICK), 1)
    baseline = np.round(rng.normal(size=n) - 0.5 * failed, 1)
    return outcomes, model, baseline, groups


def _naive_rates(
    outcomes: NDArray[np.int64], score: NDArray[np.float64], rate: float, weights: NDArray[np.float64]
) -> list[float]:
    """Sort, take the top share (ties at the cut accepted together), count each failure code."""
    n_accept = int(np.ceil(rate * score.size - 1e-9))
    threshold = np.sort(score)[::-1][n_accept - 1]
    accepted = score >= threshold
    return [
        float(np.sum(weights * (accepted & (outcomes == c))) / np.sum(weights * accepted))
        for c in FAILURE_CODES
    ]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rates_and_intervals_match_a_naive_loop(seed: int) -> None:
    outcomes, model, baseline, groups = _picks(seed)
    grid = [0.1, 0.25, 0.5, 0.8, 1.0]
    result = failure_breakdown(
        outcomes, model, baseline, groups=groups, acceptance=grid, n_replicates=40, seed=seed
    )
    assert result.codes == ("no_pick", "drop_in_tote", "amnesty", "multipick", "mispick", "damage")
    ones = np.ones(outcomes.size)
    codes, n_groups = group_codes(groups, outcomes.size)
    counts = scene_resample_counts(n_groups, n_replicates=40, seed=seed)
    for k, rate in enumerate(grid):
        expected_model = _naive_rates(outcomes, model, rate, ones)
        expected_baseline = _naive_rates(outcomes, baseline, rate, ones)
        np.testing.assert_allclose(result.model_rate.estimate[k], expected_model, rtol=0, atol=1e-12)
        np.testing.assert_allclose(result.baseline_rate.estimate[k], expected_baseline, rtol=0, atol=1e-12)
        with np.errstate(invalid="ignore", divide="ignore"):
            change = np.array(expected_model) / np.array(expected_baseline) - 1
        change[~np.isfinite(change)] = np.nan  # no baseline failures of that code: undefined
        np.testing.assert_allclose(result.relative_change.estimate[k], change, rtol=0, atol=1e-12)
        reps_model = np.array(
            [_naive_rates(outcomes, model, rate, row[codes].astype(float)) for row in counts]
        )
        reps_base = np.array(
            [_naive_rates(outcomes, baseline, rate, row[codes].astype(float)) for row in counts]
        )
        np.testing.assert_allclose(
            result.model_rate.low[k], np.quantile(reps_model, 0.025, axis=0), atol=1e-12
        )
        np.testing.assert_allclose(
            result.model_rate.high[k], np.quantile(reps_model, 0.975, axis=0), atol=1e-12
        )
        # The baseline's interval from the baseline's own replicates (the model's differ).
        np.testing.assert_allclose(
            result.baseline_rate.low[k], np.quantile(reps_base, 0.025, axis=0), atol=1e-12
        )
        np.testing.assert_allclose(
            result.baseline_rate.high[k], np.quantile(reps_base, 0.975, axis=0), atol=1e-12
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            reps_change = reps_model / reps_base - 1
        reps_change[~np.isfinite(reps_change)] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # codes absent from every replicate
            low, high = np.nanquantile(reps_change, [0.025, 0.975], axis=0)
        np.testing.assert_allclose(result.relative_change.low[k], low, atol=1e-12)
        np.testing.assert_allclose(result.relative_change.high[k], high, atol=1e-12)
    # Model and baseline differ where it is checked: equal intervals would hide a swapped source.
    assert not np.allclose(result.model_rate.high[:-1], result.baseline_rate.high[:-1], equal_nan=True)
    assert np.all(result.model_acceptance >= np.array(grid) - 1e-12)


def test_a_model_that_avoids_mispicks_shows_a_negative_change() -> None:
    outcomes, model, baseline, groups = _picks(0)
    result = failure_breakdown(
        outcomes, model, baseline, groups=groups, acceptance=[0.5], n_replicates=200, seed=0
    )
    mispick = result.codes.index("mispick")
    assert result.relative_change.high[0, mispick] < 0
    assert result.relative_change.low[0, mispick] <= result.relative_change.estimate[0, mispick]
    # At full acceptance both accept every pick: the same rates, no change.
    full = failure_breakdown(
        outcomes, model, baseline, groups=groups, acceptance=[1.0], n_replicates=20, seed=0
    )
    np.testing.assert_allclose(full.relative_change.estimate, 0.0, atol=1e-12)


def test_bad_input() -> None:
    outcomes, model, baseline, groups = _picks(0)
    with pytest.raises(ValueError, match="unknown codes"):
        failure_breakdown(outcomes + 7, model, baseline, groups=groups)
    with pytest.raises(ValueError, match="baseline_score has"):
        failure_breakdown(outcomes, model, baseline[:-1], groups=groups)
    with pytest.raises(ValueError, match="acceptance rates must lie"):
        failure_breakdown(outcomes, model, baseline, groups=groups, acceptance=[1.2])
    with pytest.raises(ValueError, match="Outcome codes"):
        failure_breakdown(outcomes.astype(float), model, baseline, groups=groups)


def test_the_float32_product_is_used_only_where_it_is_exact() -> None:
    small = np.array([[0, 3, 16]], dtype=np.int32)
    assert _product_dtype(small, np.array([1000.0, 2.0**20 - 1])) is np.float32
    assert _product_dtype(small, np.array([2.0**20])) is np.float64  # 16 x 2**20 = 2**24
    assert _product_dtype(np.array([[40]], dtype=np.int32), np.array([5.0e5])) is np.float64


def test_float32_and_float64_products_give_identical_breakdowns(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    n = 20_000
    groups = rng.integers(0, 500, n)
    outcomes = rng.choice([o.value for o in Outcome], n)
    model, baseline = rng.normal(size=n), rng.normal(size=n)
    fast = failure_breakdown(outcomes, model, baseline, groups=groups, n_replicates=64, seed=5)
    monkeypatch.setattr(breakdown_module, "_product_dtype", lambda counts, totals: np.float64)
    exact = failure_breakdown(outcomes, model, baseline, groups=groups, n_replicates=64, seed=5)
    for name in ("model_rate", "baseline_rate", "relative_change"):
        for bound in ("estimate", "low", "high"):
            np.testing.assert_array_equal(
                getattr(getattr(fast, name), bound), getattr(getattr(exact, name), bound)
            )
