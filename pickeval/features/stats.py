"""Order statistics by sorting: median, nearest-rank percentile, distinct values.

numpy sorts integer and float arrays with vectorised (SIMD) kernels; at the sizes the features meet
(nine values to a few tens of thousands) a sort is several times faster than ``np.partition``,
``np.median`` or ``np.unique``. The results are identical: the k-th value of the sorted array is the
k-th smallest, and the median of an even count is the mean of the two middle values, computed the way
``np.median`` computes it (``np.mean`` of the pair, in the array's dtype).
"""

from __future__ import annotations

import numpy as np

NAN = float("nan")


def median(values: np.ndarray) -> float:
    """``np.median`` of a 1-D array without NaN; NaN when empty."""
    n = values.size
    if n == 0:
        return NAN
    ordered = np.sort(values)
    half = n // 2
    if n % 2:
        return float(ordered[half])
    return float(np.mean(ordered[half - 1 : half + 1]))


def nearest_rank(values: np.ndarray, percentile: float) -> float:
    """The value at rank ``round(percentile / 100 * (n - 1))`` of the sorted non-empty ``values``."""
    rank = round(percentile / 100.0 * (values.size - 1))
    return float(np.sort(values, axis=None)[rank])


def distinct(values: np.ndarray) -> np.ndarray:
    """The distinct values of ``values`` (any shape), sorted."""
    ordered = np.sort(values, axis=None)
    if ordered.size == 0:
        return ordered
    keep = np.empty(ordered.size, dtype=bool)
    keep[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return ordered[keep]
