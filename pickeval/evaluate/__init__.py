"""Evaluation runs over the lake: every model on the same picks of a split, every metric, stored.

Above the models (it scores picks with them) and the pure metrics of `pickeval.metrics` (arrays
only); `evaluate_models` (checkpoints and built-ins) and `evaluate_predictions` (scores already
computed) are the entries. One overlap rule for every path: `pickeval.evaluate.overlap`.
`evaluate_policies` estimates each model as the cell's picker from an exploration log
(`pickeval.evaluate.policy_eval`).
"""

from __future__ import annotations

from pickeval.evaluate.overlap import Overlap, TrainTestOverlapError, check_overlap
from pickeval.evaluate.policy_eval import PolicyEvalOptions, evaluate_policies
from pickeval.evaluate.policy_inputs import PolicyEvaluationError
from pickeval.evaluate.policy_rows import PolicyEvaluationRun, read_policy_run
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
    "PolicyEvalOptions",
    "PolicyEvaluationError",
    "PolicyEvaluationRun",
    "TrainTestOverlapError",
    "check_overlap",
    "evaluate_models",
    "evaluate_policies",
    "evaluate_predictions",
    "read_policy_run",
    "read_run",
    "stored_scores",
]
