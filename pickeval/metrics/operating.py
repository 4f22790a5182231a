"""Operating points: the threshold a cell would run at, and the confusion matrix there.

A pick is accepted when ``score >= threshold``; the positive class is success (label 1). Tied
scores are never split: all picks tied at the threshold are accepted together, so a requested
acceptance rate is met or exceeded (never undershot) by the smallest margin the ties allow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics._checks import binary_labels, finite_scores
from pickeval.metrics.errors import MetricError
from pickeval.metrics.ranking import _counts_at_thresholds

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

# Slack for rate * n landing a hair above an integer (0.3 * 10 = 3.0000000000000004).
_RATE_SLACK = 1e-9


@dataclass(frozen=True)
class OperatingPoint:
    """Confusion matrix when accepting picks with ``score >= threshold``, and its rates."""

    threshold: float
    tp: int
    fp: int
    tn: int
    fn: int

    @property
    def n(self) -> int:
        return self.tp + self.fp + self.tn + self.fn

    @property
    def tpr(self) -> float:
        """Share of successes accepted (recall); nan without successes."""
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def fpr(self) -> float:
        """Share of failures accepted; nan without failures."""
        return _ratio(self.fp, self.fp + self.tn)

    @property
    def precision(self) -> float:
        """Success rate among accepted picks; nan when nothing is accepted."""
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def acceptance(self) -> float:
        """Share of all picks accepted."""
        return _ratio(self.tp + self.fp, self.n)


def _ratio(numerator: int, denominator: int) -> float:
    return numerator / denominator if denominator else math.nan


def confusion_at(y_true: ArrayLike, y_score: ArrayLike, threshold: float) -> OperatingPoint:
    """Accepted successes (tp) and failures (fp), rejected failures (tn) and successes (fn)."""
    y = binary_labels(y_true, both_classes=False)
    s = finite_scores(y_score, y.size)
    if math.isnan(threshold):
        msg = "threshold is NaN; pass a number (+inf accepts nothing, -inf accepts everything)"
        raise MetricError(msg)
    accepted = s >= threshold
    tp = int(np.count_nonzero(accepted & y))
    fp = int(np.count_nonzero(accepted & ~y))
    n_pos = int(np.count_nonzero(y))
    return OperatingPoint(threshold=float(threshold), tp=tp, fp=fp, tn=y.size - n_pos - fp, fn=n_pos - tp)


def acceptance_thresholds(
    y_score: NDArray[np.float64], acceptance: NDArray[np.float64]
) -> NDArray[np.float64]:
    """For each requested acceptance rate, the highest threshold accepting at least that share of picks.

    A rate of 0 gives +inf (accept nothing). Vectorised over the rates; ``y_score`` must be finite.
    """
    rates = np.asarray(acceptance, dtype=np.float64)
    if np.isnan(rates).any() or rates.min(initial=0.0) < 0.0 or rates.max(initial=0.0) > 1.0:
        msg = f"acceptance rates must lie in [0, 1], got {rates.tolist()[:5]}"
        raise MetricError(msg)
    n = y_score.size
    n_accept = np.ceil(rates * n - _RATE_SLACK).astype(np.intp).clip(0, n)
    descending = np.sort(y_score)[::-1]
    return np.where(n_accept > 0, descending[np.maximum(n_accept - 1, 0)], np.inf)


def threshold_at_acceptance(y_true: ArrayLike, y_score: ArrayLike, acceptance: float) -> OperatingPoint:
    """Operating point accepting at least ``acceptance`` (a share in [0, 1]) of the picks.

    The threshold is the highest score whose acceptance reaches the share; ties at it are all
    accepted, so ``result.acceptance`` may exceed the request where scores tie.
    """
    y = binary_labels(y_true, both_classes=False)
    s = finite_scores(y_score, y.size)
    threshold = float(acceptance_thresholds(s, np.array([acceptance]))[0])
    return confusion_at(y, s, threshold)


def threshold_at_fpr(y_true: ArrayLike, y_score: ArrayLike, max_fpr: float) -> OperatingPoint:
    """Operating point with the most accepted successes among those accepting at most ``max_fpr`` of failures.

    Among thresholds with equally many successes the highest (fewest failures) wins;
    +inf (accept nothing) when even the highest score lets through more failures than allowed.
    """
    if not 0.0 <= max_fpr <= 1.0:
        msg = f"max_fpr must lie in [0, 1], got {max_fpr}"
        raise MetricError(msg)
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    fps, tps, thresholds = _counts_at_thresholds(y, s)
    allowed = np.flatnonzero(fps <= max_fpr * fps[-1] + _RATE_SLACK)
    if allowed.size:
        # Lower thresholds that add no success only add failures: take the highest with the most successes.
        best = int(np.searchsorted(tps, tps[allowed[-1]], side="left"))
        threshold = float(thresholds[best])
    else:
        threshold = math.inf
    return confusion_at(y, s, threshold)


def threshold_youden(y_true: ArrayLike, y_score: ArrayLike) -> OperatingPoint:
    """Operating point maximising Youden's J = tpr - fpr; on equal J the highest threshold wins."""
    y = binary_labels(y_true)
    s = finite_scores(y_score, y.size)
    fps, tps, thresholds = _counts_at_thresholds(y, s)
    youden_j = tps / tps[-1] - fps / fps[-1]
    return confusion_at(y, s, float(thresholds[int(np.argmax(youden_j))]))
