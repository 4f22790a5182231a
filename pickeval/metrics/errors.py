"""The error of the pure metrics."""

from __future__ import annotations

from pickeval.errors import PickevalError

__all__ = ["MetricError"]


class MetricError(PickevalError, ValueError):
    """A metric cannot be computed from the arrays given (one class only, lengths differ, NaN scores).

    A `ValueError` too: callers written against scikit-learn's metrics catch it as they would theirs."""
