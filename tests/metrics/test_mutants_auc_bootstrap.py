"""The fast scene bootstrap of the AUC (``pickeval.metrics.auc_bootstrap``) against a naive loop over
every (success, failure) pair, where mutation testing (``make mutation``) asked for it: weights big
enough to overflow 32-bit products, replicates without one class, the fields of the result, the
refusals word for word and the jackknife on groups of one class."""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.metrics import auc_bootstrap, scene_bootstrap_auc, scene_bootstrap_auc_difference
from pickeval.metrics._checks import group_codes
from pickeval.metrics.auc_bootstrap import _jackknife_aucs, grouped_midranks
from pickeval.metrics.bootstrap import bca_interval
from pickeval.metrics.errors import MetricError
from pickeval.metrics.resample import block_counts, scene_resample_counts

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray


def naive_weighted_auc(y: NDArray[np.bool_], s: NDArray[np.float64], weights: NDArray[np.int64]) -> float:
    """Sum over successes i and failures j of w_i w_j [s_i > s_j, ties 1/2] / (W_success W_failure)."""
    pos = np.flatnonzero(y)
    neg = np.flatnonzero(~y)
    numerator = 0.0
    for i in pos:
        for j in neg:
            win = 1.0 if s[i] > s[j] else 0.5 if s[i] == s[j] else 0.0
            numerator += float(weights[i]) * float(weights[j]) * win
    denominator = float(weights[pos].sum()) * float(weights[neg].sum())
    return numerator / denominator if denominator else float("nan")


def small_case() -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64], NDArray[np.str_]]:
    """Seven scenes of 1 to 6 picks, scores on a coarse grid (ties inside and across classes and
    scenes), scene labels out of sorted order, one scene of successes only, one of failures only."""
    rng = np.random.default_rng(7)
    labels = np.array(["s9", "s3", "s5", "s1", "s7", "s2", "s8"])
    sizes = np.array([3, 6, 1, 4, 5, 2, 4])
    groups = np.repeat(labels, sizes)
    y = rng.random(groups.size) < 0.5
    y[groups == "s5"] = True
    y[groups == "s2"] = False
    s1 = np.round(rng.random(groups.size) * 4) / 4 + 0.25 * y
    s2 = np.round(rng.random(groups.size) * 3) / 3
    return y, s1, s2, groups


def test_every_replicate_is_the_naive_weighted_auc_of_its_draws() -> None:
    y, s1, s2, groups = small_case()
    codes, n_groups = group_codes(groups, y.size)
    got = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=60, seed=3, n_threads=1)
    diff = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=60, seed=3, n_threads=1)
    counts = scene_resample_counts(n_groups, n_replicates=60, seed=3)
    expected1 = np.array([naive_weighted_auc(y, s1, row[codes].astype(np.int64)) for row in counts])
    expected2 = np.array([naive_weighted_auc(y, s2, row[codes].astype(np.int64)) for row in counts])
    np.testing.assert_allclose(got.replicates, expected1, rtol=0, atol=1e-12)
    np.testing.assert_allclose(diff.replicates, expected1 - expected2, rtol=0, atol=1e-12)
    ones = np.ones(y.size, dtype=np.int64)
    assert got.estimate == pytest.approx(naive_weighted_auc(y, s1, ones), abs=1e-12)
    assert diff.estimate == pytest.approx(
        naive_weighted_auc(y, s1, ones) - naive_weighted_auc(y, s2, ones), abs=1e-12
    )
    finite = np.isfinite(expected1)
    assert got.n_replicates == diff.n_replicates == int(finite.sum())
    assert (got.n_groups, diff.n_groups) == (7, 7)
    assert (got.method, got.confidence) == ("percentile", 0.95)
    low, high = np.quantile(expected1[finite], [0.025, 0.975])
    assert (got.low, got.high) == pytest.approx((low, high), abs=1e-12)


def test_replicates_that_draw_one_class_only_are_nan_and_dropped() -> None:
    # Two scenes, one of successes and one of failures: a replicate that draws one scene twice
    # has no pair to compare (NaN); those drawing both give the full data's AUC.
    y = np.array([True, True, False, False])
    s = np.array([0.9, 0.4, 0.5, 0.1])
    groups = np.array(["a", "a", "b", "b"])
    got = scene_bootstrap_auc(y, s, groups=groups, n_replicates=40, seed=0, n_threads=1)
    counts = scene_resample_counts(2, n_replicates=40, seed=0)
    both = (counts > 0).all(axis=1)
    assert 0 < both.sum() < 40
    np.testing.assert_array_equal(np.isnan(got.replicates), ~both)
    np.testing.assert_allclose(got.replicates[both], 0.75, rtol=0, atol=1e-15)
    assert got.n_replicates == int(both.sum())


def test_weights_too_big_for_32_bit_products_give_the_same_aucs(monkeypatch: pytest.MonkeyPatch) -> None:
    """The AUC of weighted picks does not change when every weight is multiplied by one factor;
    with 40,000 times the counts, weight x cumulative weight overflows 32 bits and must not."""
    y, s1, s2, groups = small_case()
    plain = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=24, seed=1, n_threads=1)

    def scaled(seed: np.random.SeedSequence, n_groups: int, n_rows: int) -> NDArray[np.int32]:
        return block_counts(seed, n_groups, n_rows) * np.int32(40_000)

    monkeypatch.setattr(auc_bootstrap, "block_counts", scaled)
    big = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=24, seed=1, n_threads=1)
    np.testing.assert_allclose(big.replicates, plain.replicates, rtol=0, atol=1e-12)


def test_the_default_thread_count_draws_the_same_replicates_as_one_thread() -> None:
    y, s1, _, groups = small_case()
    one = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=50, seed=9, n_threads=1)
    default = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=50, seed=9)
    np.testing.assert_array_equal(one.replicates, default.replicates)
    assert scene_bootstrap_auc(y, s1, groups=groups, seed=9).replicates.size == 1000
    assert scene_bootstrap_auc_difference(y, s1, s1[::-1], groups=groups, seed=9).replicates.size == 1000


@pytest.mark.parametrize("n_threads", [0, -1])
def test_a_thread_count_below_one_is_refused_word_for_word(n_threads: int) -> None:
    y, s1, _, groups = small_case()
    calls: tuple[Callable[[], object], ...] = (
        lambda: scene_bootstrap_auc(y, s1, groups=groups, n_replicates=10, n_threads=n_threads),
        lambda: scene_bootstrap_auc_difference(y, s1, s1, groups=groups, n_replicates=9, n_threads=n_threads),
    )
    for call in calls:
        with pytest.raises(MetricError) as refused:
            call()
        assert str(refused.value) == f"n_threads must be positive or None, got {n_threads}"


def test_one_group_is_refused_word_for_word() -> None:
    y, s1, s2, _ = small_case()
    one = np.zeros(y.size)
    expected = "groups holds a single group; a scene bootstrap needs at least two groups (ideally dozens)"
    calls: tuple[Callable[[], object], ...] = (
        lambda: scene_bootstrap_auc(y, s1, groups=one),
        lambda: scene_bootstrap_auc_difference(y, s1, s2, groups=one),
    )
    for call in calls:
        with pytest.raises(MetricError) as refused:
            call()
        assert str(refused.value) == expected


def test_each_score_is_named_in_its_refusal() -> None:
    y, s1, s2, groups = small_case()
    bad = s2.copy()
    bad[0] = np.nan
    with pytest.raises(MetricError, match=r"^y_score2 contains NaN"):
        scene_bootstrap_auc_difference(y, s1, bad, groups=groups)
    with pytest.raises(MetricError, match=r"^y_score1 contains NaN"):
        scene_bootstrap_auc_difference(y, bad, s1, groups=groups)
    with pytest.raises(MetricError, match=r"^y_score contains NaN"):
        scene_bootstrap_auc(y, bad, groups=groups)


def test_the_jackknife_leaves_out_scenes_of_one_class_by_refitting() -> None:
    y, s1, _, groups = small_case()
    codes, n_groups = group_codes(groups, y.size)
    expected = [naive_weighted_auc(y, s1, (codes != g).astype(np.int64)) for g in range(n_groups)]
    np.testing.assert_allclose(_jackknife_aucs(y, s1, codes, n_groups), expected, rtol=0, atol=1e-12)


def test_a_jackknife_that_removes_a_class_is_nan() -> None:
    # Leaving out the one scene of failures leaves no pair: NaN, not an error.
    y = np.array([True, False, True, True, False])
    s = np.array([0.8, 0.3, 0.6, 0.2, 0.5])
    codes = np.array([0, 0, 1, 1, 2])
    got = _jackknife_aucs(y, s, codes, 3)
    expected = [naive_weighted_auc(y, s, (codes != g).astype(np.int64)) for g in range(3)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
    y2 = np.array([True, True, False, False])
    got2 = _jackknife_aucs(y2, np.array([0.1, 0.2, 0.3, 0.4]), np.array([0, 0, 1, 1]), 2)
    assert np.isnan(got2).all()


def test_bca_uses_the_paired_jackknife_of_the_difference() -> None:
    """The difference's BCa interval equals one computed by hand from its replicates and the
    difference of the two jackknifes (bootstrap.bca_interval is checked against scipy elsewhere)."""
    y, s1, s2, groups = small_case()
    codes, n_groups = group_codes(groups, y.size)
    got = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=80, seed=4, method="bca")
    jack = _jackknife_aucs(y, s1, codes, n_groups) - _jackknife_aucs(y, s2, codes, n_groups)
    finite = got.replicates[np.isfinite(got.replicates)]
    assert (got.low, got.high) == pytest.approx(bca_interval(got.estimate, finite, jack, 0.95), abs=1e-12)
    single = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=80, seed=4, method="bca", confidence=0.8)
    jack1 = _jackknife_aucs(y, s1, codes, n_groups)
    finite1 = single.replicates[np.isfinite(single.replicates)]
    assert (single.low, single.high) == pytest.approx(
        bca_interval(single.estimate, finite1, jack1, 0.8), abs=1e-12
    )
    assert (single.method, single.confidence) == ("bca", 0.8)


def test_grouped_midranks_of_nothing_and_of_ties_across_groups() -> None:
    assert grouped_midranks(np.empty(0), np.empty(0, dtype=np.intp)).size == 0
    values = np.array([1.0, 1.0, 1.0, 2.0, 1.0, 0.0])
    codes = np.array([1, 0, 1, 1, 0, 1])
    # group 0: [1.0, 1.0] -> 1.5 each; group 1: [1.0, 1.0, 2.0, 0.0] -> 2.5, 2.5, 4, 1
    np.testing.assert_array_equal(grouped_midranks(values, codes), [2.5, 1.5, 2.5, 4.0, 1.5, 1.0])


def test_scenes_of_one_class_give_nan_without_a_warning() -> None:
    """NaN is the answer where leaving a scene out (or a replicate) removes a class: no RuntimeWarning
    reaches the user of an evaluation for it."""
    y, s1, s2, groups = small_case()
    codes, n_groups = group_codes(groups, y.size)
    y2 = np.array([True, True, False, False])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert np.isnan(_jackknife_aucs(y2, np.array([0.1, 0.2, 0.3, 0.4]), np.array([0, 0, 1, 1]), 2)).all()
        _jackknife_aucs(y, s1, codes, n_groups)
        scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=50, seed=0, method="bca")
        two = np.array(["a", "a", "b", "b"])
        s = np.array([0.9, 0.4, 0.5, 0.1])
        got = scene_bootstrap_auc(y2, s, groups=two, n_replicates=40, seed=0, method="bca")
    assert got.n_replicates < 40  # replicates that drew one scene twice have one class only
