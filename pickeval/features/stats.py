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


def _sortable(values: np.ndarray) -> np.ndarray:
    """``values`` as a dtype numpy sorts with its vectorised kernels on every x86 CPU: those of 8- and
    16-bit integers need AVX-512 (Ice Lake or later); elsewhere a ``uint16`` image sorts several times
    slower than the same values as ``int32`` (the conversion included). The same order either way."""
    if values.dtype.kind in "iu" and values.dtype.itemsize < 4:
        return values.astype(np.int32)
    return values


def nearest_rank(values: np.ndarray, percentile: float) -> float:
    """The value at rank ``round(percentile / 100 * (n - 1))`` of the sorted non-empty ``values``."""
    rank = round(percentile / 100.0 * (values.size - 1))
    return float(np.sort(_sortable(values), axis=None)[rank])


def distinct(values: np.ndarray) -> np.ndarray:
    """The distinct values of ``values`` (any shape), sorted (as ``int32`` for narrower integers)."""
    ordered = np.sort(_sortable(values), axis=None)
    if ordered.size == 0:
        return ordered
    keep = np.empty(ordered.size, dtype=bool)
    keep[0] = True
    np.not_equal(ordered[1:], ordered[:-1], out=keep[1:])
    return ordered[keep]
