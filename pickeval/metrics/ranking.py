"""Ranking metrics of a score against binary outcomes: ROC AUC, ROC and precision-recall curves.

The positive class is a successful pick (label 1); a higher score means "more likely to succeed".
Every function sorts once, O(n log n), and treats tied scores exactly: a tie between a success and
a failure counts one half in the AUC, and tied scores share one threshold on the curves.
Labels of one class only raise ``ValueError`` (scikit-learn warns and returns NaN instead).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics._checks import binary_labels, finite_scores

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def midranks(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Ranks 1..n of ``x`` where tied values share the mean of the ranks they span."""
    order = np.argsort(x, kind="stable")
    ordered = x[order]
    starts_level = np.empty(x.size, dtype=np.bool_)
    starts_level[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=starts_level[1:])
    level = np.cumsum(starts_level) - 1
    starts = np.flatnonzero(starts_level)
    ends = np.append(starts[1:], x.size)
    ranks = np.empty(x.size, dtype=np.float64)
    ranks[order] = ((starts + 1 + ends) / 2.0)[level]
    return ranks


def roc_auc_score(y_true: ArrayLike, y_score: ArrayLike) -> float:
    """Area under the ROC curve: P(score of a success > score of a failure), ties counting one half.

    Exact (Mann-Whitney U from midranks), equal to ``sklearn.metrics.roc_auc_score``.
    """
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    n_pos = int(np.count_nonzero(y))
    n_neg = y.size - n_pos
    rank_sum = float(midranks(s)[y].sum())
    return (rank_sum - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg)


def _counts_at_thresholds(
    y: NDArray[np.bool_], s: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """False and true positives when accepting ``score >= t``, for each distinct score ``t`` descending."""
    order = np.argsort(s, kind="stable")[::-1]
    s_desc = s[order]
    y_desc = y[order]
    # The last index of each run of tied scores: all tied picks are accepted together.
    threshold_idxs = np.append(np.flatnonzero(np.diff(s_desc)), y.size - 1)
    tps = np.cumsum(y_desc, dtype=np.float64)[threshold_idxs]
    fps = 1.0 + threshold_idxs - tps
    return fps, tps, s_desc[threshold_idxs]


def roc_curve(
    y_true: ArrayLike, y_score: ArrayLike, *, drop_intermediate: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """ROC curve ``(fpr, tpr, thresholds)``, point k accepting ``score >= thresholds[k]``.

    Matches ``sklearn.metrics.roc_curve`` for both settings of ``drop_intermediate``: the default
    drops points collinear with their neighbours (they never change the area); the first point is
    (0, 0) at threshold +inf.
    """
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    fps, tps, thresholds = _counts_at_thresholds(y, s)
    if drop_intermediate and fps.size > 2:
        corner = np.logical_or(np.diff(fps, 2), np.diff(tps, 2))
        keep = np.flatnonzero(np.concatenate(([True], corner, [True])))
        fps, tps, thresholds = fps[keep], tps[keep], thresholds[keep]
    fps = np.append(0.0, fps)
    tps = np.append(0.0, tps)
    thresholds = np.append(np.inf, thresholds)
    return fps / fps[-1], tps / tps[-1], thresholds


def precision_recall_curve(
    y_true: ArrayLike, y_score: ArrayLike, *, drop_intermediate: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Precision-recall curve ``(precision, recall, thresholds)``; matches sklearn's.

    Thresholds ascend; ``precision`` and ``recall`` have one more entry, the final (1, 0) point.
    """
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    fps, tps, thresholds = _counts_at_thresholds(y, s)
    if drop_intermediate and fps.size > 2:
        # Points with equal recall are a vertical segment; only its two ends are needed.
        changes = np.logical_or(np.diff(tps[:-1]), np.diff(tps[1:]))
        keep = np.flatnonzero(np.concatenate(([True], changes, [True])))
        fps, tps, thresholds = fps[keep], tps[keep], thresholds[keep]
    precision = tps / (tps + fps)  # tps + fps >= 1: every threshold accepts at least one pick
    recall = tps / tps[-1]
    return (
        np.append(precision[::-1], 1.0),
        np.append(recall[::-1], 0.0),
        thresholds[::-1].copy(),
    )


def average_precision_score(y_true: ArrayLike, y_score: ArrayLike) -> float:
    """Average precision: sum over thresholds of precision times the recall gained there (a step sum).

    The definition of ``sklearn.metrics.average_precision_score`` (no interpolation).
    """
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    fps, tps, _ = _counts_at_thresholds(y, s)
    recall_gain = np.diff(tps, prepend=0.0) / tps[-1]
    return float(max(0.0, np.sum(recall_gain * (tps / (tps + fps)))))
