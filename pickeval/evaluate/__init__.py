"""Evaluation runs over the lake: every model on the same picks of a split, every metric, stored.

Above the models (it scores picks with them) and the pure metrics of `pickeval.metrics` (arrays
only); `evaluate_models` (checkpoints and built-ins) and `evaluate_predictions` (scores already
computed) are the entries. One overlap rule for every path: `pickeval.evaluate.overlap`.
"""

from __future__ import annotations

from pickeval.evaluate.overlap import Overlap, TrainTestOverlapError, check_overlap
from pickeval.evaluate.rows import MetricRow
from pickeval.evaluate.run import (
    EvaluationOptions,
    EvaluationRun,
    ModelScores,
    evaluate_models,
    evaluate_predictions,
    read_run,
    stored_scores,
)

__all__ = [
    "EvaluationOptions",
    "EvaluationRun",
    "MetricRow",
    "ModelScores",
    "Overlap",
    "TrainTestOverlapError",
    "check_overlap",
    "evaluate_models",
    "evaluate_predictions",
    "read_run",
    "stored_scores",
]
