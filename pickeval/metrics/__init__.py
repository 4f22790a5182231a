"""Metrics of the evaluation layer: arrays of labels and scores in, typed results out.

Labels are 1 for a successful pick (the positive class) and 0 for a failure; higher scores mean
"more likely to succeed". ``*_score`` metrics are better when higher, ``*_loss`` when lower.
"""

from __future__ import annotations

from pickeval.metrics.auc_bootstrap import scene_bootstrap_auc, scene_bootstrap_auc_difference
from pickeval.metrics.bootstrap import BootstrapInterval, scene_bootstrap
from pickeval.metrics.breakdown import (
    DEFAULT_ACCEPTANCE_GRID,
    FailureBreakdown,
    RatesWithInterval,
    failure_breakdown,
)
from pickeval.metrics.calibration import (
    brier_score_loss,
    calibration_curve,
    expected_calibration_error,
    log_loss,
)
from pickeval.metrics.delong import (
    AucCovariance,
    DelongResult,
    DelongTestResult,
    delong,
    delong_covariance,
    delong_test,
)
from pickeval.metrics.exploration import (
    ExplorationSize,
    epsilon_greedy_ess_per_scene,
    epsilon_greedy_probabilities,
    ess_per_scene,
    exploration_power,
    exploration_size,
)
from pickeval.metrics.off_policy import (
    ESTIMATORS,
    OffPolicyEstimate,
    OffPolicyEvaluation,
    argmax_target,
    off_policy_estimates,
)
from pickeval.metrics.operating import (
    OperatingPoint,
    confusion_at,
    threshold_at_acceptance,
    threshold_at_fpr,
    threshold_youden,
)
from pickeval.metrics.ranking import (
    average_precision_score,
    precision_recall_curve,
    roc_auc_score,
    roc_curve,
)
from pickeval.metrics.resample import scene_resample_counts
from pickeval.metrics.slices import SliceMetrics, slice_metrics

__all__ = [
    "DEFAULT_ACCEPTANCE_GRID",
    "ESTIMATORS",
    "AucCovariance",
    "BootstrapInterval",
    "DelongResult",
    "DelongTestResult",
    "ExplorationSize",
    "FailureBreakdown",
    "OffPolicyEstimate",
    "OffPolicyEvaluation",
    "OperatingPoint",
    "RatesWithInterval",
    "SliceMetrics",
    "argmax_target",
    "average_precision_score",
    "brier_score_loss",
    "calibration_curve",
    "confusion_at",
    "delong",
    "delong_covariance",
    "delong_test",
    "epsilon_greedy_ess_per_scene",
    "epsilon_greedy_probabilities",
    "ess_per_scene",
    "expected_calibration_error",
    "exploration_power",
    "exploration_size",
    "failure_breakdown",
    "log_loss",
    "off_policy_estimates",
    "precision_recall_curve",
    "roc_auc_score",
    "roc_curve",
    "scene_bootstrap",
    "scene_bootstrap_auc",
    "scene_bootstrap_auc_difference",
    "scene_resample_counts",
    "slice_metrics",
    "threshold_at_acceptance",
    "threshold_at_fpr",
    "threshold_youden",
]
