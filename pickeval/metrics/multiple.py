"""Corrections for comparing several models with one baseline at once.

Testing k models against the baseline, each at level alpha, declares at least one of them different
by chance far more often than alpha. Holm's step-down procedure (Holm 1979) keeps the family-wise
error rate at alpha and is uniformly more powerful than Bonferroni's: sort the p-values, compare
the i-th smallest with alpha / (k - i + 1), stop at the first that fails. The adjusted p-values
below are those of R's ``p.adjust(method = "holm")``: a hypothesis is rejected at level alpha
exactly when its adjusted p-value is at most alpha.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["holm_adjust", "holm_reject"]


def _p_values(p_values: ArrayLike, n_tests: int | None) -> tuple[NDArray[np.float64], int]:
    p = np.asarray(p_values, dtype=np.float64)
    if p.ndim != 1:
        msg = f"p_values must be one-dimensional, got shape {p.shape}"
        raise MetricError(msg)
    if np.isnan(p).any() or (p < 0).any() or (p > 1).any():
        msg = "p_values must lie in [0, 1] (drop the comparisons without a p-value first)"
        raise MetricError(msg)
    m = p.size if n_tests is None else n_tests
    if m < p.size:
        msg = f"n_tests={n_tests} is smaller than the {p.size} p-values given"
        raise MetricError(msg)
    return p, m


def holm_adjust(p_values: ArrayLike, *, n_tests: int | None = None) -> NDArray[np.float64]:
    """Holm-adjusted p-values, in the order given.

    ``n_tests`` counts comparisons whose p-values are not passed (R's ``n`` argument): each of them
    could only have made the correction stricter, so their p-values are taken as 1.
    """
    p, m = _p_values(p_values, n_tests)
    if p.size == 0:
        return p.copy()
    order = np.argsort(p, kind="stable")
    steps = m - np.arange(p.size, dtype=np.float64)  # m, m - 1, ... for the smallest p first
    # A step-down procedure: once a hypothesis is kept, every larger p-value is kept too, so the
    # adjusted values never decrease along the sorted order.
    adjusted_sorted = np.minimum(1.0, np.maximum.accumulate(steps * p[order]))
    adjusted = np.empty_like(p)
    adjusted[order] = adjusted_sorted
    return adjusted


def holm_reject(p_values: ArrayLike, *, alpha: float = 0.05, n_tests: int | None = None) -> NDArray[np.bool_]:
    """Which hypotheses Holm's procedure rejects at family-wise level ``alpha``."""
    if not (0.0 < alpha < 1.0) or not math.isfinite(alpha):
        msg = f"alpha must lie in (0, 1), got {alpha}"
        raise MetricError(msg)
    return holm_adjust(p_values, n_tests=n_tests) <= alpha
