from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from sklearn import metrics as skm

from pickeval.metrics import (
    scene_bootstrap,
    scene_bootstrap_auc,
    scene_bootstrap_auc_difference,
    scene_resample_counts,
)
from pickeval.metrics._checks import group_codes
from pickeval.metrics.auc_bootstrap import _jackknife_aucs, grouped_midranks

from ._data import SEEDS, scenes

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from pickeval.metrics.bootstrap import IntervalMethod


def test_counts_draw_each_replicate_as_many_groups_as_there_are() -> None:
    counts = scene_resample_counts(37, n_replicates=21, seed=5)
    assert counts.shape == (21, 37)
    np.testing.assert_array_equal(counts.sum(axis=1), 37)
    np.testing.assert_array_equal(counts, scene_resample_counts(37, n_replicates=21, seed=5))
    assert not np.array_equal(counts, scene_resample_counts(37, n_replicates=21, seed=6))
    # A longer run extends a shorter one: replicate r does not depend on how many follow.
    np.testing.assert_array_equal(counts, scene_resample_counts(37, n_replicates=30, seed=5)[:21])


def test_replicates_keep_scenes_whole() -> None:
    rng = np.random.default_rng(0)
    groups = rng.choice(np.array(["s07", "s01", "s13", "s02", "s05"]), size=40)
    y = rng.random(40) < 0.5
    seen: list[NDArray[np.int64]] = []

    def record(y_rep: NDArray[np.generic], pick_ids: NDArray[np.generic]) -> float:
        seen.append(np.asarray(pick_ids, dtype=np.int64))
        return 0.0

    scene_bootstrap(record, y, np.arange(40), groups=groups, n_replicates=25, seed=11)
    codes, n_groups = group_codes(groups, 40)
    counts = scene_resample_counts(n_groups, n_replicates=25, seed=11)
    assert len(seen) == 26  # 25 replicates, then the estimate on all picks
    for row, picks in zip(counts, seen[:25], strict=True):
        # Every pick of a drawn scene appears exactly as often as its scene was drawn.
        np.testing.assert_array_equal(np.bincount(picks, minlength=40), row[codes])


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("method", ["percentile", "bca"])
def test_fast_auc_bootstrap_equals_the_generic_one_with_sklearn(seed: int, method: IntervalMethod) -> None:
    y, s1, _, groups = scenes(seed)
    generic = scene_bootstrap(
        skm.roc_auc_score,
        y,
        s1,
        groups=groups,
        n_replicates=60,
        seed=seed,
        method=method,
    )
    fast = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=60, seed=seed, method=method)
    np.testing.assert_allclose(fast.replicates, generic.replicates, rtol=0, atol=1e-12)
    assert fast.estimate == pytest.approx(skm.roc_auc_score(y, s1), abs=1e-12)
    assert (fast.low, fast.high) == pytest.approx((generic.low, generic.high), abs=1e-12)
    assert (fast.n_replicates, fast.n_groups, fast.method) == (60, 60, method)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("method", ["percentile", "bca"])
def test_paired_difference_uses_the_same_scenes_for_both_scores(seed: int, method: IntervalMethod) -> None:
    y, s1, s2, groups = scenes(seed)

    def difference(y_rep: NDArray[np.generic], both: NDArray[np.generic]) -> float:
        return float(skm.roc_auc_score(y_rep, both[:, 0]) - skm.roc_auc_score(y_rep, both[:, 1]))

    generic = scene_bootstrap(
        difference,
        y,
        np.column_stack((s1, s2)),
        groups=groups,
        n_replicates=50,
        seed=seed,
        method=method,
    )
    fast = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=50, seed=seed, method=method)
    np.testing.assert_allclose(fast.replicates, generic.replicates, rtol=0, atol=1e-12)
    assert (fast.low, fast.high) == pytest.approx((generic.low, generic.high), abs=1e-12)


def test_thread_count_does_not_change_the_replicates() -> None:
    y, s1, s2, groups = scenes(3, n_groups=200)
    one = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=45, seed=1, n_threads=1)
    three = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=45, seed=1, n_threads=3)
    np.testing.assert_array_equal(one.replicates, three.replicates)
    other = scene_bootstrap_auc_difference(y, s1, s2, groups=groups, n_replicates=45, seed=2, n_threads=1)
    assert not np.array_equal(one.replicates, other.replicates)


@pytest.mark.parametrize("seed", SEEDS)
def test_delete_one_group_jackknife_equals_refitting(seed: int) -> None:
    y, s1, _, groups = scenes(seed, n_groups=25)
    codes, n_groups = group_codes(groups, y.size)
    expected = [skm.roc_auc_score(y[codes != g], s1[codes != g]) for g in range(n_groups)]
    np.testing.assert_allclose(_jackknife_aucs(y, s1, codes, n_groups), expected, rtol=0, atol=1e-12)


def test_grouped_midranks_restart_in_each_group() -> None:
    values = np.array([2.0, 1.0, 2.0, 5.0, 5.0, 3.0])
    codes = np.array([0, 0, 0, 1, 1, 1])
    np.testing.assert_array_equal(grouped_midranks(values, codes), [2.5, 1.0, 2.5, 2.5, 2.5, 1.0])


def test_bca_moves_a_skewed_interval() -> None:
    y, s1, _, groups = scenes(0, n_groups=40)
    percentile = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=300, seed=0)
    bca = scene_bootstrap_auc(y, s1, groups=groups, n_replicates=300, seed=0, method="bca")
    np.testing.assert_array_equal(percentile.replicates, bca.replicates)
    assert (bca.low, bca.high) != (percentile.low, percentile.high)
    assert bca.low < bca.estimate < bca.high


def test_bad_input() -> None:
    y, s1, _, groups = scenes(0)
    with pytest.raises(ValueError, match="single group"):
        scene_bootstrap_auc(y, s1, groups=np.zeros(y.size))
    with pytest.raises(ValueError, match="method"):
        scene_bootstrap_auc(y, s1, groups=groups, method="basic")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_replicates"):
        scene_bootstrap_auc(y, s1, groups=groups, n_replicates=1)
    with pytest.raises(ValueError, match="groups has 3 values"):
        scene_bootstrap_auc(y, s1, groups=[1, 2, 3])
    with pytest.raises(ValueError, match="n_threads"):
        scene_bootstrap_auc(y, s1, groups=groups, n_threads=0)
    with pytest.raises(ValueError, match="one entry per pick"):
        scene_bootstrap(skm.roc_auc_score, y, s1[:-1], groups=groups)
