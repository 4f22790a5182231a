"""Calibration of predicted success probabilities: Brier score, log loss, reliability curve, ECE."""

from __future__ import annotations

from typing import TYPE_CHECKING, Literal

import numpy as np

from pickeval.metrics._checks import binary_labels, probabilities
from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

BinStrategy = Literal["uniform", "quantile"]


def brier_score_loss(y_true: ArrayLike, y_prob: ArrayLike) -> float:
    """Mean squared difference between the predicted success probability and the outcome (0/1)."""
    y = binary_labels(y_true, both_classes=False)
    p = probabilities(y_prob, y.size)
    return float(np.mean((y - p) ** 2))


def log_loss(y_true: ArrayLike, y_prob: ArrayLike) -> float:
    """Mean negative log-likelihood of the outcomes; probabilities clipped to ``[eps, 1 - eps]``.

    ``eps`` is float64's machine epsilon, as in ``sklearn.metrics.log_loss``, so a confident wrong
    prediction costs about 36 nats rather than infinity.
    """
    y = binary_labels(y_true, both_classes=False)
    p = probabilities(y_prob, y.size)
    eps = float(np.finfo(np.float64).eps)
    # Clip the probability of the observed outcome (after taking 1 - p), the order sklearn uses.
    p_observed = np.clip(np.where(y, p, 1.0 - p), eps, 1.0 - eps)
    return float(-np.mean(np.log(p_observed)))


def _bin_ids(p: NDArray[np.float64], n_bins: int, strategy: BinStrategy) -> NDArray[np.intp]:
    if not isinstance(n_bins, int | np.integer) or n_bins < 1:
        msg = f"n_bins must be a positive integer, got {n_bins!r}"
        raise MetricError(msg)
    if strategy == "quantile":
        edges = np.percentile(p, np.linspace(0.0, 1.0, n_bins + 1) * 100)
    elif strategy == "uniform":
        edges = np.linspace(0.0, 1.0, n_bins + 1)
    else:
        msg = f"strategy must be 'uniform' or 'quantile', got {strategy!r}"
        raise MetricError(msg)
    # Inner edges only, left-closed bins: sklearn's binning, so the curves agree bin for bin.
    return np.searchsorted(edges[1:-1], p)


def _binned(
    y_true: ArrayLike, y_prob: ArrayLike, n_bins: int, strategy: BinStrategy
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Per non-empty bin: observed success rate, mean predicted probability, number of picks."""
    y = binary_labels(y_true, both_classes=False)
    p = probabilities(y_prob, y.size)
    ids = _bin_ids(p, n_bins, strategy)
    total = np.bincount(ids, minlength=n_bins).astype(np.float64)
    observed = np.bincount(ids, weights=y.astype(np.float64), minlength=n_bins)
    predicted = np.bincount(ids, weights=p, minlength=n_bins)
    nonempty = total > 0
    n = total[nonempty]
    return observed[nonempty] / n, predicted[nonempty] / n, n


def calibration_curve(
    y_true: ArrayLike, y_prob: ArrayLike, *, n_bins: int = 5, strategy: BinStrategy = "uniform"
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Reliability curve ``(prob_true, prob_pred)`` over non-empty bins.

    Bin for bin as ``sklearn.calibration.calibration_curve``.

    ``uniform`` bins split [0, 1] evenly; ``quantile`` bins hold about equally many picks.
    """
    prob_true, prob_pred, _ = _binned(y_true, y_prob, n_bins, strategy)
    return prob_true, prob_pred


def expected_calibration_error(
    y_true: ArrayLike, y_prob: ArrayLike, *, n_bins: int = 10, strategy: BinStrategy = "uniform"
) -> float:
    """Pick-weighted mean over bins of |observed success rate - mean predicted probability|.

    Uses the bins of :func:`calibration_curve`; lower is better (0 = calibrated on these bins).
    """
    prob_true, prob_pred, n = _binned(y_true, y_prob, n_bins, strategy)
    return float(np.sum(n * np.abs(prob_true - prob_pred)) / n.sum())
