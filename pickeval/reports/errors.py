"""The family of the report layer's errors."""

from __future__ import annotations

from pickeval.errors import PickevalError

__all__ = ["ReportError"]


class ReportError(PickevalError):
    """A report cannot be built or written; the message names the file or the run and the fix."""
