"""Validation of the arrays every metric takes: labels, scores, groups."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


def binary_labels(y_true: ArrayLike, *, name: str = "y_true", both_classes: bool = True) -> NDArray[np.bool_]:
    """``y_true`` as booleans (1/True = success, the positive class); rejects anything but 0/1."""
    y = np.asarray(y_true)
    if y.ndim != 1:
        msg = f"{name} must be one-dimensional, got shape {y.shape}; pass one label per pick"
        raise MetricError(msg)
    if y.size == 0:
        msg = f"{name} is empty; pass at least one success and one failure"
        raise MetricError(msg)
    if y.dtype != np.bool_:
        if not (np.issubdtype(y.dtype, np.number)):
            msg = f"{name} must hold 0/1 or booleans, got dtype {y.dtype}"
            raise MetricError(msg)
        if np.issubdtype(y.dtype, np.floating) and np.isnan(y).any():
            msg = f"{name} contains NaN; drop the picks without a label"
            raise MetricError(msg)
        values = np.unique(y)
        if not np.isin(values, (0, 1)).all():
            msg = f"{name} must hold only 0 (failure) and 1 (success), found values {values[:5].tolist()}"
            raise MetricError(msg)
        y = y == 1
    if both_classes:
        n_pos = int(np.count_nonzero(y))
        if n_pos in (0, y.size):
            only = "successes (1)" if n_pos else "failures (0)"
            msg = f"{name} holds only {only}; the metric needs both classes"
            raise MetricError(msg)
    return y


def finite_scores(y_score: ArrayLike, n: int, *, name: str = "y_score") -> NDArray[np.float64]:
    """``y_score`` as float64 of length ``n``; rejects NaN and infinities."""
    s = np.asarray(y_score, dtype=np.float64)
    if s.ndim != 1:
        msg = f"{name} must be one-dimensional, got shape {s.shape}; pass one score per pick"
        raise MetricError(msg)
    if s.size != n:
        msg = f"{name} has {s.size} values but y_true has {n}; pass one score per pick"
        raise MetricError(msg)
    if not np.isfinite(s).all():
        bad = "NaN" if np.isnan(s).any() else "infinite values"
        msg = f"{name} contains {bad}; drop or impute those picks first"
        raise MetricError(msg)
    return s


def probabilities(y_prob: ArrayLike, n: int, *, name: str = "y_prob") -> NDArray[np.float64]:
    """Finite scores that must also lie in [0, 1]."""
    p = finite_scores(y_prob, n, name=name)
    if p.min() < 0.0 or p.max() > 1.0:
        msg = f"{name} has values outside [0, 1] (min {p.min()}, max {p.max()}); pass probabilities"
        raise MetricError(msg)
    return p


def group_codes(groups: ArrayLike, n: int, *, name: str = "groups") -> tuple[NDArray[np.intp], int]:
    """Dense codes 0..G-1 for any hashable-per-element group labels, and G."""
    g = np.asarray(groups)
    if g.ndim != 1:
        msg = f"{name} must be one-dimensional, got shape {g.shape}; pass one group id per pick"
        raise MetricError(msg)
    if g.size != n:
        msg = f"{name} has {g.size} values but y_true has {n}; pass one group id per pick"
        raise MetricError(msg)
    uniques, codes = np.unique(g, return_inverse=True)
    return codes.astype(np.intp, copy=False), int(uniques.size)


def confidence_level(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        msg = f"confidence must lie strictly between 0 and 1, got {confidence}; e.g. confidence=0.95"
        raise MetricError(msg)
    return float(confidence)
