"""Message definitions, lake table schemas, outcome codes and the format version."""

from __future__ import annotations

from pickeval.schemas.classes import SEMANTIC_CLASSES, class_index
from pickeval.schemas.outcomes import FAILURE_CODES, OUTCOME_NAMES, Outcome
from pickeval.schemas.version import FORMAT_VERSION, FormatVersionError, check_format_version

__all__ = [
    "FAILURE_CODES",
    "FORMAT_VERSION",
    "OUTCOME_NAMES",
    "SEMANTIC_CLASSES",
    "FormatVersionError",
    "Outcome",
    "check_format_version",
    "class_index",
]
