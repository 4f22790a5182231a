"""Scene bootstrap of the ROC AUC and of the paired difference of two AUCs, all replicates at once.

A replicate that draws group g c_g times weighs each of its picks by c_g, and its AUC is the
weighted Mann-Whitney statistic

    AUC = sum over successes i and failures j of c_i c_j [s_i > s_j, ties 1/2] / (W_success W_failure).

The picks are sorted once per score; per replicate, the weighted count of failures below each
success is a cumulative sum over the failures in that fixed order, so a replicate costs O(n) array
passes and no sort. Replicates run in blocks over threads (numpy releases the GIL in these passes);
the draws depend only on the seed, not on the thread count.

BCa's acceleration uses the exact delete-one-group jackknife, from each pick's count of the other
class it out-ranks in the full data (its DeLong structural component) and the within-group pairs.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics._checks import binary_labels, confidence_level, finite_scores, group_codes
from pickeval.metrics.bootstrap import BootstrapInterval, IntervalMethod, check_method, summarise
from pickeval.metrics.errors import MetricError
from pickeval.metrics.ranking import midranks
from pickeval.metrics.resample import block_counts, check_replicates, iter_blocks

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

_INT32_MAX = np.iinfo(np.int32).max


def grouped_midranks(values: NDArray[np.float64], codes: NDArray[np.intp]) -> NDArray[np.float64]:
    """Midranks of ``values`` within each group (ranks restart at 1 in every group)."""
    n = values.size
    if n == 0:
        return np.empty(0)
    order = np.lexsort((values, codes))
    v, c = values[order], codes[order]
    new_group = np.empty(n, dtype=np.bool_)
    new_group[0] = True
    np.not_equal(c[1:], c[:-1], out=new_group[1:])
    new_level = new_group.copy()
    new_level[1:] |= v[1:] != v[:-1]
    level_starts = np.flatnonzero(new_level)
    level_ends = np.append(level_starts[1:], n)
    group_start = np.flatnonzero(new_group)[np.cumsum(new_group)[level_starts] - 1]
    level_rank = (level_starts - group_start + 1 + level_ends - group_start) / 2.0
    ranks = np.empty(n)
    ranks[order] = level_rank[np.cumsum(new_level) - 1]
    return ranks


@dataclass(frozen=True)
class _RankedScore:
    """One score sorted once: what every replicate's weighted AUC needs."""

    failure_groups: NDArray[np.intp]  # group of each failure, failures in ascending score
    success_groups: NDArray[np.intp]  # group of each success, successes in ascending score
    failures_at_or_below: NDArray[np.intp]  # per success: failures with score <= its score
    tied: NDArray[np.intp]  # successes tied with at least one failure
    failures_below_tied: NDArray[np.intp]  # per tied success: failures with a strictly lower score

    @classmethod
    def build(cls, y: NDArray[np.bool_], s: NDArray[np.float64], codes: NDArray[np.intp]) -> _RankedScore:
        order = np.argsort(s, kind="stable")
        ys, ss, gs = y[order], s[order], codes[order]
        failure_scores, success_scores = ss[~ys], ss[ys]
        below = np.searchsorted(failure_scores, success_scores, side="left")
        at_or_below = np.searchsorted(failure_scores, success_scores, side="right")
        tied = np.flatnonzero(below != at_or_below)
        return cls(gs[~ys], gs[ys], at_or_below, tied, below[tied])

    def numerators(self, counts: NDArray[np.signedinteger]) -> NDArray[np.float64]:
        """Weighted count of (success above failure) pairs, ties one half, per row of ``counts``."""
        rows = counts.shape[0]
        # Cumulative failure weight after the first k failures; column 0 is "none yet".
        failure_weight = np.zeros((rows, self.failure_groups.size + 1), dtype=counts.dtype)
        np.take(counts, self.failure_groups, axis=1, out=failure_weight[:, 1:])
        np.cumsum(failure_weight[:, 1:], axis=1, out=failure_weight[:, 1:])
        success_weight = np.take(counts, self.success_groups, axis=1)
        below = np.take(failure_weight, self.failures_at_or_below, axis=1)
        np.multiply(below, success_weight, out=below)
        total: NDArray[np.float64] = below.sum(axis=1, dtype=np.int64).astype(np.float64)
        if self.tied.size:
            # Tied failures were counted whole above; take back half of them.
            tied_failures = np.take(failure_weight, self.failures_at_or_below[self.tied], axis=1)
            tied_failures -= np.take(failure_weight, self.failures_below_tied, axis=1)
            tied_failures *= success_weight[:, self.tied]
            total -= 0.5 * tied_failures.sum(axis=1, dtype=np.int64)
        return total


def _replicate_aucs(
    ranked: list[_RankedScore],
    y: NDArray[np.bool_],
    codes: NDArray[np.intp],
    n_groups: int,
    *,
    n_replicates: int,
    seed: int | None,
    n_threads: int | None,
) -> NDArray[np.float64]:
    """AUC of each score in each replicate, shape (len(ranked), n_replicates); NaN where a class is absent."""
    successes_per_group = np.bincount(codes[y], minlength=n_groups).astype(np.int64)
    failures_per_group = np.bincount(codes[~y], minlength=n_groups).astype(np.int64)
    out = np.empty((len(ranked), n_replicates))
    blocks = list(iter_blocks(seed, n_groups, n_replicates))

    def run(block: tuple[int, np.random.SeedSequence, int]) -> None:
        first, child, rows = block
        counts = block_counts(child, n_groups, rows)
        # int32 passes are fastest; the products weight x cumulative weight must still fit.
        biggest = int(counts.max())
        if biggest * biggest * y.size > _INT32_MAX:
            counts = counts.astype(np.int64)
        # Integer products, not float BLAS: BLAS threads would spin on the cores the replicate
        # threads need (on two cores they took half the CPU time and all of the threads' gain).
        weights = counts.astype(np.int64)
        with np.errstate(invalid="ignore", divide="ignore"):
            pairs = (weights @ successes_per_group).astype(np.float64) * (
                weights @ failures_per_group
            ).astype(np.float64)
            for k, score in enumerate(ranked):
                out[k, first : first + rows] = score.numerators(counts) / pairs

    workers = n_threads if n_threads is not None else min(4, os.cpu_count() or 1)
    if workers < 1:
        msg = f"n_threads must be positive or None, got {n_threads}"
        raise MetricError(msg)
    if workers == 1:
        for block in blocks:
            run(block)
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            list(pool.map(run, blocks))
    return out


def _jackknife_aucs(
    y: NDArray[np.bool_], s: NDArray[np.float64], codes: NDArray[np.intp], n_groups: int
) -> NDArray[np.float64]:
    """AUC with each group left out in turn (NaN where that removes a class), O(n log n)."""
    n_pos = int(np.count_nonzero(y))
    n_neg = y.size - n_pos
    rank_all = midranks(s)
    # Failures each success out-ranks, and successes out-ranking each failure (ties one half).
    success_wins = rank_all[y] - midranks(s[y])
    failure_losses = n_pos - (rank_all[~y] - midranks(s[~y]))
    pos_codes, neg_codes = codes[y], codes[~y]
    within = grouped_midranks(s, codes)[y] - grouped_midranks(s[y], pos_codes)
    touching = (
        np.bincount(pos_codes, weights=success_wins, minlength=n_groups)
        + np.bincount(neg_codes, weights=failure_losses, minlength=n_groups)
        - np.bincount(pos_codes, weights=within, minlength=n_groups)
    )
    numerator = float(success_wins.sum())
    pos_left = n_pos - np.bincount(pos_codes, minlength=n_groups)
    neg_left = n_neg - np.bincount(neg_codes, minlength=n_groups)
    with np.errstate(invalid="ignore", divide="ignore"):
        jackknife: NDArray[np.float64] = (numerator - touching) / (pos_left * neg_left)
        return jackknife


def _prepare(
    y_true: ArrayLike, scores: list[tuple[ArrayLike, str]], groups: ArrayLike
) -> tuple[NDArray[np.bool_], list[NDArray[np.float64]], NDArray[np.intp], int]:
    y = binary_labels(y_true)
    checked = [finite_scores(s, y.size, name=name) for s, name in scores]
    codes, n_groups = group_codes(groups, y.size)
    if n_groups < 2:
        msg = "groups holds a single group; a scene bootstrap needs at least two groups (ideally dozens)"
        raise MetricError(msg)
    return y, checked, codes, n_groups


def _auc(y: NDArray[np.bool_], s: NDArray[np.float64]) -> float:
    n_pos = int(np.count_nonzero(y))
    return float((midranks(s)[y].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * (y.size - n_pos)))


def scene_bootstrap_auc(
    y_true: ArrayLike,
    y_score: ArrayLike,
    *,
    groups: ArrayLike,
    n_replicates: int = 1000,
    seed: int | None = None,
    method: IntervalMethod = "percentile",
    confidence: float = 0.95,
    n_threads: int | None = None,
) -> BootstrapInterval:
    """Scene-bootstrap interval of the ROC AUC.

    The same replicates as ``scene_bootstrap(roc_auc_score, ...)`` with the same seed, without re-sorting.

    Replicates without successes or without failures are dropped (``n_replicates`` counts the rest).
    """
    method = check_method(method)
    confidence = confidence_level(confidence)
    n_replicates = check_replicates(n_replicates)
    y, (s,), codes, n_groups = _prepare(y_true, [(y_score, "y_score")], groups)
    replicates = _replicate_aucs(
        [_RankedScore.build(y, s, codes)],
        y,
        codes,
        n_groups,
        n_replicates=n_replicates,
        seed=seed,
        n_threads=n_threads,
    )[0]
    jackknife = _jackknife_aucs(y, s, codes, n_groups) if method == "bca" else None
    return summarise(
        _auc(y, s), replicates, jackknife=jackknife, method=method, confidence=confidence, n_groups=n_groups
    )


def scene_bootstrap_auc_difference(
    y_true: ArrayLike,
    y_score1: ArrayLike,
    y_score2: ArrayLike,
    *,
    groups: ArrayLike,
    n_replicates: int = 1000,
    seed: int | None = None,
    method: IntervalMethod = "percentile",
    confidence: float = 0.95,
    n_threads: int | None = None,
) -> BootstrapInterval:
    """Paired scene-bootstrap interval of AUC(``y_score1``) - AUC(``y_score2``); same scenes for both."""
    method = check_method(method)
    confidence = confidence_level(confidence)
    n_replicates = check_replicates(n_replicates)
    y, (s1, s2), codes, n_groups = _prepare(y_true, [(y_score1, "y_score1"), (y_score2, "y_score2")], groups)
    aucs = _replicate_aucs(
        [_RankedScore.build(y, s1, codes), _RankedScore.build(y, s2, codes)],
        y,
        codes,
        n_groups,
        n_replicates=n_replicates,
        seed=seed,
        n_threads=n_threads,
    )
    jackknife = None
    if method == "bca":
        jackknife = _jackknife_aucs(y, s1, codes, n_groups) - _jackknife_aucs(y, s2, codes, n_groups)
    return summarise(
        _auc(y, s1) - _auc(y, s2),
        aucs[0] - aucs[1],
        jackknife=jackknife,
        method=method,
        confidence=confidence,
        n_groups=n_groups,
    )
