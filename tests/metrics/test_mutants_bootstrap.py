"""The BCa interval where its bias correction is decided by ties and by one-sided replicates, pinned
where mutation testing (``make mutation``) found it unpinned: scipy's BCa (the oracle of
test_intervals.py) counts no ties, and continuous replicates never sit on one side only."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm  # type: ignore[import-untyped]  # scipy comes with scikit-learn, no stubs

from pickeval.metrics.bootstrap import GroupedPicks, bca_interval, scene_bootstrap, summarise
from pickeval.metrics.errors import MetricError
from pickeval.metrics.resample import block_counts, check_replicates, scene_resample_counts

SYMMETRIC_JACKKNIFE = np.array([0.70, 0.71, 0.72])  # deviations cancel: no acceleration


def _expected(replicates: np.ndarray, share_below: float, confidence: float = 0.95) -> tuple[float, float]:
    """Efron's BCa with zero acceleration: levels Phi(2 z0 + z_alpha)."""
    z0 = norm.ppf(share_below)
    alpha = 1.0 - confidence
    levels = [norm.cdf(2 * z0 + norm.ppf(q)) for q in (alpha / 2, 1 - alpha / 2)]
    low, high = np.quantile(replicates, levels)
    return float(low), float(high)


def test_replicates_tied_with_the_estimate_count_one_half_each() -> None:
    """Symmetric replicates with a third of them on the estimate: no bias, the percentile interval."""
    replicates = np.concatenate([np.linspace(0.40, 0.49, 40), np.full(40, 0.5), np.linspace(0.51, 0.60, 40)])
    low, high = bca_interval(0.5, replicates, SYMMETRIC_JACKKNIFE, 0.95)
    assert (low, high) == pytest.approx(tuple(np.quantile(replicates, [0.025, 0.975])), abs=1e-12)


def test_more_ties_below_shift_the_interval_by_the_half_counts() -> None:
    replicates = np.concatenate([np.linspace(0.40, 0.49, 30), np.full(20, 0.5), np.linspace(0.51, 0.60, 50)])
    got = bca_interval(0.5, replicates, SYMMETRIC_JACKKNIFE, 0.95)
    assert got == pytest.approx(_expected(replicates, (30 + 10) / 100), abs=1e-12)


@pytest.mark.parametrize(("side", "share"), [("above", 0.5 / 200), ("below", 1 - 0.5 / 200)])
def test_replicates_all_on_one_side_are_kept_half_a_replicate_inside(side: str, share: float) -> None:
    offsets = np.linspace(0.01, 0.2, 200)
    replicates = 0.5 + offsets if side == "above" else 0.5 - offsets
    got = bca_interval(0.5, replicates, SYMMETRIC_JACKKNIFE, 0.95)
    assert got == pytest.approx(_expected(replicates, share), abs=1e-12)


def test_a_jackknife_without_spread_has_no_acceleration() -> None:
    """Equal leave-out estimates: the acceleration is 0 (not undefined), so BCa is Phi(2 z0 + z)."""
    replicates = np.concatenate([np.linspace(0.40, 0.49, 30), np.linspace(0.51, 0.60, 70)])
    got = bca_interval(0.5, replicates, np.full(5, 0.7), 0.9)
    assert got == pytest.approx(_expected(replicates, 0.3, confidence=0.9), abs=1e-12)
    # NaN leave-out estimates (a class removed) are dropped before the acceleration.
    with_nan = np.array([0.7, np.nan, 0.7, 0.7])
    assert bca_interval(0.5, replicates, with_nan, 0.9) == got
    assert bca_interval(0.5, replicates, np.full(3, np.nan), 0.9) == got


def test_the_acceleration_is_efrons_from_the_jackknife() -> None:
    """a = sum(d^3) / (6 sum(d^2)^1.5), d = mean - leave-out estimate; levels Phi(z0 + (z0+z)/(1-a(z0+z)))."""
    replicates = np.linspace(0.3, 0.7, 101)
    jack = np.array([0.50, 0.52, 0.47, 0.60, 0.49])
    d = jack.mean() - jack
    a = np.sum(d**3) / (6 * np.sum(d**2) ** 1.5)
    z0 = norm.ppf((50 + 0.5) / 101)
    levels = [norm.cdf(z0 + (z0 + z) / (1 - a * (z0 + z))) for z in (norm.ppf(0.05), norm.ppf(0.95))]
    expected = tuple(np.quantile(replicates, levels))
    assert bca_interval(0.5, replicates, jack, 0.9) == pytest.approx(expected, abs=1e-12)


def test_two_finite_replicates_are_enough_and_one_is_refused_word_for_word() -> None:
    two = summarise(
        0.5, np.array([0.4, np.nan, 0.6]), jackknife=None, method="percentile", confidence=0.5, n_groups=3
    )
    assert (two.low, two.high) == pytest.approx(tuple(np.quantile([0.4, 0.6], [0.25, 0.75])), abs=1e-15)
    assert (two.n_replicates, two.n_groups, two.estimate) == (2, 3, 0.5)
    assert two.replicates.size == 3  # the NaN kept in the replicates, not counted
    with pytest.raises(MetricError) as refused:
        summarise(
            0.5,
            np.array([0.4, np.nan, np.inf]),
            jackknife=None,
            method="percentile",
            confidence=0.9,
            n_groups=3,
        )
    assert str(refused.value) == (
        "only 1 of 3 replicates gave a finite value; the groups are too few or too unbalanced for a bootstrap"
    )


def test_the_generic_bootstrap_defaults_and_result_fields() -> None:
    rng = np.random.default_rng(2)
    values = rng.random(30)
    groups = np.repeat(np.array(["c", "a", "b", "e", "d"]), 6)

    def mean(v: np.ndarray, _s: np.ndarray) -> float:
        return float(np.mean(v.astype(np.float64)))

    got = scene_bootstrap(mean, values, values, groups=groups, seed=1)
    assert (got.n_replicates, got.n_groups, got.method, got.confidence) == (1000, 5, "percentile", 0.95)
    assert got.replicates.size == 1000
    assert got.estimate == pytest.approx(values.mean(), abs=1e-15)


def test_picks_of_a_multiset_of_groups_are_each_group_s_picks_as_often_as_counted() -> None:
    codes = np.array([2, 0, 2, 1, 0, 2, 3])
    picks = GroupedPicks(codes, 5)  # group 4 has no picks
    counts = np.array([2, 0, 1, 3, 1])
    naive = [i for g, c in enumerate(counts) for _ in range(c) for i in np.flatnonzero(codes == g)]
    np.testing.assert_array_equal(picks.picks_of(counts), naive)
    assert picks.picks_of(np.zeros(5, dtype=np.int64)).size == 0
    # Within a group the picks keep their order, also where numpy's default sort would not (past
    # 16 elements): the same seed gives the same replicates, bit for bit, on any numpy.
    many = np.random.default_rng(0).integers(0, 4, size=300)
    counts = np.array([1, 2, 0, 1])
    naive = [i for g, c in enumerate(counts) for _ in range(c) for i in np.flatnonzero(many == g)]
    np.testing.assert_array_equal(GroupedPicks(many, 4).picks_of(counts), naive)


def test_a_bca_jackknife_over_blocks_leaves_out_contiguous_blocks_of_sorted_groups() -> None:
    rng = np.random.default_rng(5)
    groups = np.repeat(np.array([7, 3, 5, 1, 9, 2, 8]), 4)  # sorted: 1 2 3 5 7 8 9
    values = rng.exponential(size=groups.size)

    def mean(v: np.ndarray, _s: np.ndarray) -> float:
        return float(np.mean(v))

    got = scene_bootstrap(
        mean, values, values, groups=groups, n_replicates=200, seed=0, method="bca", max_jackknife_groups=3
    )
    blocks = [(1, 2, 3), (5, 7), (8, 9)]  # group index * 3 // 7: 0 0 0 1 1 2 2
    jack = np.array([values[~np.isin(groups, b)].mean() for b in blocks])
    expected = bca_interval(got.estimate, got.replicates, jack, 0.95)
    assert (got.low, got.high) == pytest.approx(expected, abs=1e-12)
    one_each = scene_bootstrap(mean, values, values, groups=groups, n_replicates=200, seed=0, method="bca")
    jack7 = np.array([values[groups != g].mean() for g in np.unique(groups)])
    assert (one_each.low, one_each.high) == pytest.approx(
        bca_interval(one_each.estimate, one_each.replicates, jack7, 0.95), abs=1e-12
    )
    assert (got.low, got.high) != (one_each.low, one_each.high)


@pytest.mark.parametrize("bad", [1, 0, -3, 2.0, "10", True])
def test_a_replicate_count_below_two_or_not_an_integer_is_refused_word_for_word(bad: object) -> None:
    with pytest.raises(MetricError) as refused:
        check_replicates(bad)  # type: ignore[arg-type]
    assert str(refused.value) == f"n_replicates must be an integer >= 2, got {bad!r}; 1000 is usual"


def test_replicate_counts_of_numpy_integers_are_plain_ints() -> None:
    got = check_replicates(np.int64(2))  # type: ignore[arg-type]  # numpy integers are accepted
    assert type(got) is int
    assert got == 2


def test_no_groups_are_refused_word_for_word() -> None:
    with pytest.raises(MetricError) as refused:
        scene_resample_counts(0, n_replicates=10)
    assert str(refused.value) == "n_groups must be positive, got 0"
    one = scene_resample_counts(1, n_replicates=3, seed=0)
    np.testing.assert_array_equal(one, [[1], [1], [1]])


def test_block_counts_are_int32_rows_of_g_draws_and_reach_the_last_group() -> None:
    seeds = np.random.SeedSequence(4).spawn(50)
    rows = [block_counts(s, 3, 8) for s in seeds]
    assert all(r.dtype == np.int32 and r.shape == (8, 3) for r in rows)
    stacked = np.concatenate(rows)
    np.testing.assert_array_equal(stacked.sum(axis=1), 3)
    assert stacked[:, 2].max() == 3  # every draw on the last group happens too
    assert block_counts(seeds[0], 3, 5).shape == (5, 3)
    np.testing.assert_array_equal(block_counts(seeds[0], 3, 5), rows[0][:5])


def test_a_jackknife_of_one_block_calls_the_metric_on_no_empty_data() -> None:
    """max_jackknife_groups=1 leaves every pick out at once: NaN, no acceleration, and the metric
    (which may refuse no picks, as scikit-learn's do) is not called on nothing."""
    values = np.random.default_rng(1).random(20)
    groups = np.arange(20) // 4

    def mean(v: np.ndarray, _s: np.ndarray) -> float:
        assert v.size > 0, "the metric was called on no picks"
        return float(np.mean(v.astype(np.float64)))

    got = scene_bootstrap(
        mean, values, values, groups=groups, n_replicates=50, seed=2, method="bca", max_jackknife_groups=1
    )
    assert (got.low, got.high) == pytest.approx(
        bca_interval(got.estimate, got.replicates, np.array([np.nan]), 0.95), abs=1e-15
    )
