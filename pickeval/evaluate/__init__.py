"""Evaluation runs over the lake: every model on the same picks of a split, every metric, stored.

Above the models (it scores picks with them) and the metric modules of `pickeval.evaluate` (which
take arrays only, so models can use them for validation metrics); `evaluate_models` is the entry.
"""

from __future__ import annotations

from pickeval.evaluate.rows import MetricRow
from pickeval.evaluate.run import EvaluationOptions, EvaluationRun, evaluate_models, read_run

__all__ = ["EvaluationOptions", "EvaluationRun", "MetricRow", "evaluate_models", "read_run"]
