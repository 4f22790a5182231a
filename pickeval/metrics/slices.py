"""AUC per slice of the picks (item class, cell, gripper, ...), with DeLong intervals.

A slice with too few successes or failures gets no number at all: an AUC from a handful of one
class is noise with a misleadingly narrow interval.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from pickeval.metrics._checks import binary_labels, confidence_level, finite_scores
from pickeval.metrics.delong import delong
from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

SliceStatus = Literal["ok", "too_small"]


@dataclass(frozen=True)
class SliceMetrics:
    """AUC of one slice; ``auc``, ``low``, ``high``, ``variance`` are None when ``too_small``."""

    value: object
    status: SliceStatus
    n: int
    n_success: int
    n_failure: int
    auc: float | None
    low: float | None
    high: float | None
    variance: float | None


def slice_metrics(
    y_true: ArrayLike,
    y_score: ArrayLike,
    slices: ArrayLike,
    *,
    min_positives: int = 10,
    min_negatives: int = 10,
    confidence: float = 0.95,
) -> tuple[SliceMetrics, ...]:
    """One :class:`SliceMetrics` per distinct value of ``slices``, in sorted order of the values.

    A slice needs at least ``min_positives`` successes and ``min_negatives`` failures (and never
    fewer than two of each, DeLong's minimum) for a number; otherwise it is ``too_small``.
    """
    y = binary_labels(y_true, both_classes=False)
    s = finite_scores(y_score, y.size)
    labels = np.asarray(slices)
    if labels.shape != y.shape:
        msg = f"slices has shape {labels.shape} but y_true has {y.shape}; pass one slice label per pick"
        raise MetricError(msg)
    for name, value in (("min_positives", min_positives), ("min_negatives", min_negatives)):
        if value < 0:
            msg = f"{name} must be >= 0, got {value}"
            raise MetricError(msg)
    confidence = confidence_level(confidence)
    values, codes = np.unique(labels, return_inverse=True)
    order = np.argsort(codes, kind="stable")
    bounds = np.searchsorted(codes[order], np.arange(values.size + 1))
    results = []
    for k, value in enumerate(values.tolist()):
        members = order[bounds[k] : bounds[k + 1]]
        n_success = int(np.count_nonzero(y[members]))
        n_failure = members.size - n_success
        big_enough = n_success >= max(min_positives, 2) and n_failure >= max(min_negatives, 2)
        if big_enough:
            result = delong(y[members], s[members], confidence=confidence)
            numbers: tuple[float | None, ...] = (result.auc, result.low, result.high, result.variance)
        else:
            numbers = (None, None, None, None)
        auc, low, high, variance = numbers
        results.append(
            SliceMetrics(
                value=value,
                status="ok" if big_enough else "too_small",
                n=int(members.size),
                n_success=n_success,
                n_failure=n_failure,
                auc=auc,
                low=low,
                high=high,
                variance=variance,
            )
        )
    return tuple(results)
