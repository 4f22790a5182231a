"""ROC, precision-recall and reliability curves on fixed grids, with scene-bootstrap bands.

A curve drawn from one test set says little about how it would look on another: the band is the
percentile interval over scene-bootstrap replicates (whole scenes drawn with replacement, the draws
of `pickeval.metrics.resample`), read vertically at fixed grid points so the replicates line up.

- ROC: at each false-positive rate ``f`` of the grid, the highest true-positive rate reached with a
  false-positive rate of at most ``f`` (the step curve of `sklearn.metrics.roc_curve` read at ``f``).
- Precision-recall: at each recall ``r``, the interpolated precision, the highest precision of any
  threshold reaching a recall of at least ``r`` (precision 1 at recall 0, as sklearn has it).
- Reliability: per uniform probability bin, the observed success rate (with its band) and the mean
  predicted probability, as `pickeval.metrics.calibration.calibration_curve` bins them.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics._checks import binary_labels, confidence_level, finite_scores, group_codes
from pickeval.metrics.bootstrap import GroupedPicks
from pickeval.metrics.errors import MetricError
from pickeval.metrics.resample import check_replicates, scene_resample_counts

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["CURVE_GRID", "CurveBand", "ReliabilityBand", "curve_bands", "pr_at", "reliability_band", "roc_at"]

CURVE_GRID: tuple[float, ...] = tuple(np.round(np.linspace(0.0, 1.0, 41), 10).tolist())
"""Grid of false-positive rates (ROC) and recalls (PR) the curves are stored at."""


@dataclass(frozen=True)
class CurveBand:
    """A curve read at ``grid``: estimate and percentile band, NaN where a replicate had no curve."""

    grid: NDArray[np.float64]
    estimate: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]


@dataclass(frozen=True)
class ReliabilityBand:
    """Per non-empty uniform bin: mean predicted probability, observed success rate and its band."""

    bins: NDArray[np.intp]
    predicted: NDArray[np.float64]
    observed: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]
    count: NDArray[np.int64]


def _cumulative(y: NDArray[np.bool_], s: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    """True and false positives accepted at each distinct threshold, highest threshold first."""
    order = np.argsort(-s, kind="stable")
    s_sorted, y_sorted = s[order], y[order]
    last_of_tie = np.r_[np.flatnonzero(np.diff(s_sorted)), s_sorted.size - 1]
    tp = np.cumsum(y_sorted)[last_of_tie].astype(np.float64)
    fp = (last_of_tie + 1 - tp).astype(np.float64)
    return tp, fp


def roc_at(y: NDArray[np.bool_], s: NDArray[np.float64], grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """True-positive rate at each false-positive rate of ``grid``; NaN when a class is absent."""
    tp, fp = _cumulative(y, s)
    n_pos, n_neg = tp[-1] if tp.size else 0.0, fp[-1] if fp.size else 0.0
    if n_pos == 0 or n_neg == 0:
        return np.full(grid.size, np.nan)
    fpr = np.r_[0.0, fp / n_neg]
    tpr = np.r_[0.0, tp / n_pos]
    # The last ROC vertex at or left of each grid point has the highest TPR there (TPR never falls).
    index = np.searchsorted(fpr, grid + 1e-12, side="right") - 1
    return np.asarray(tpr[index], np.float64)


def pr_at(y: NDArray[np.bool_], s: NDArray[np.float64], grid: NDArray[np.float64]) -> NDArray[np.float64]:
    """Interpolated precision at each recall of ``grid``; NaN without successes."""
    tp, fp = _cumulative(y, s)
    n_pos = tp[-1] if tp.size else 0.0
    if n_pos == 0:
        return np.full(grid.size, np.nan)
    # sklearn's first point: recall 0 at precision 1 (nothing accepted, nothing wrong).
    recall = np.r_[0.0, tp / n_pos]
    precision = np.r_[1.0, tp / (tp + fp)]
    best_from = np.maximum.accumulate(precision[::-1])[::-1]  # best precision at this recall or beyond
    index = np.searchsorted(recall, grid - 1e-12, side="left")
    return np.asarray(best_from[np.minimum(index, recall.size - 1)], np.float64)


def _band(
    estimate: NDArray[np.float64], replicates: NDArray[np.float64], confidence: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    tail = (1.0 - confidence) / 2.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns give NaN bounds, as meant
        low = np.nanquantile(replicates, tail, axis=0)
        high = np.nanquantile(replicates, 1.0 - tail, axis=0)
    return np.asarray(low, np.float64), np.asarray(high, np.float64)


def curve_bands(
    y_true: ArrayLike,
    y_score: ArrayLike,
    *,
    groups: ArrayLike,
    grid: ArrayLike = CURVE_GRID,
    n_replicates: int = 1000,
    seed: int | None = None,
    confidence: float = 0.95,
) -> tuple[CurveBand, CurveBand]:
    """The ROC and precision-recall curves of ``y_score`` at ``grid`` with scene-bootstrap bands."""
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    at = np.asarray(grid, np.float64)
    confidence = confidence_level(confidence)
    codes, n_groups = group_codes(groups, y.size)
    picks = GroupedPicks(codes, n_groups)
    counts = scene_resample_counts(n_groups, n_replicates=check_replicates(n_replicates), seed=seed)
    roc = np.empty((counts.shape[0], at.size))
    pr = np.empty((counts.shape[0], at.size))
    for r in range(counts.shape[0]):
        idx = picks.picks_of(counts[r])
        roc[r], pr[r] = roc_at(y[idx], s[idx], at), pr_at(y[idx], s[idx], at)
    bands = []
    for estimate, replicates in ((roc_at(y, s, at), roc), (pr_at(y, s, at), pr)):
        low, high = _band(estimate, replicates, confidence)
        bands.append(CurveBand(at, estimate, low, high))
    return bands[0], bands[1]


def reliability_band(
    y_true: ArrayLike,
    y_prob: ArrayLike,
    *,
    groups: ArrayLike,
    n_bins: int = 10,
    n_replicates: int = 1000,
    seed: int | None = None,
    confidence: float = 0.95,
) -> ReliabilityBand:
    """Observed success rate per uniform probability bin, with a scene-bootstrap band."""
    y = binary_labels(y_true, both_classes=False)
    p = finite_scores(y_prob, y.size)
    if p.min() < 0.0 or p.max() > 1.0:
        msg = f"y_prob has values outside [0, 1] (min {p.min()}, max {p.max()}); pass probabilities"
        raise MetricError(msg)
    confidence = confidence_level(confidence)
    # Left-closed uniform bins on the inner edges: the binning of `calibration_curve`.
    ids = np.searchsorted(np.linspace(0.0, 1.0, n_bins + 1)[1:-1], p)
    codes, n_groups = group_codes(groups, y.size)
    # Per group and bin: picks and successes, so a replicate is a product with the draw counts.
    cell = codes * n_bins + ids
    size = n_groups * n_bins
    total = np.bincount(cell, minlength=size).reshape(n_groups, n_bins).astype(np.float64)
    wins = np.bincount(cell, weights=y.astype(np.float64), minlength=size).reshape(n_groups, n_bins)
    predicted = np.bincount(ids, weights=p, minlength=n_bins)
    count = total.sum(axis=0)
    nonempty = np.flatnonzero(count > 0)
    counts = scene_resample_counts(n_groups, n_replicates=check_replicates(n_replicates), seed=seed)
    with np.errstate(invalid="ignore", divide="ignore"):
        replicates = (counts @ wins) / (counts @ total)
        observed = wins.sum(axis=0) / count
    low, high = _band(observed, replicates, confidence)
    return ReliabilityBand(
        bins=nonempty.astype(np.intp),
        predicted=predicted[nonempty] / count[nonempty],
        observed=observed[nonempty],
        low=low[nonempty],
        high=high[nonempty],
        count=count[nonempty].astype(np.int64),
    )
