"""The metrics of one model (and of one model against the baseline) as rows of the ``evaluations``
table: one `MetricRow` per number, with its interval, the picks it was computed on and the method."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.auc_bootstrap import scene_bootstrap_auc, scene_bootstrap_auc_difference
from pickeval.metrics.breakdown import FailureBreakdown, failure_breakdown
from pickeval.metrics.calibration import brier_score_loss, expected_calibration_error, log_loss
from pickeval.metrics.curves import curve_bands, reliability_band
from pickeval.metrics.delong import delong, delong_test
from pickeval.metrics.operating import (
    OperatingPoint,
    threshold_at_acceptance,
    threshold_at_fpr,
    threshold_youden,
)
from pickeval.metrics.ranking import average_precision_score
from pickeval.metrics.slices import slice_metrics

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = [
    "MetricRow",
    "Picks",
    "Where",
    "bootstrap_seed",
    "breakdown_rows",
    "coverage_rows",
    "curve_rows",
    "model_rows",
    "overlap_rows",
    "pair_rows",
    "setting_rows",
    "slice_rows",
]

SETTING = "setting."
"""Prefix of the rows that store a run's settings (``setting.seed``, ``setting.n_replicates``, ...)."""
OVERLAP = "training_overlap."
"""Prefix of the rows that store how many evaluated picks a model learned from."""


def bootstrap_seed(seed: int, *model_ids: str) -> int:
    """The seed of the bootstrap stream of one model (or one model against the baseline): derived from
    the run's ``seed`` and the model ids only, so a model's intervals do not depend on which other
    models share the run, nor on their order."""
    digest = hashlib.sha256("\n".join([str(seed), *model_ids]).encode()).digest()
    return int.from_bytes(digest[:8], "big")


def setting_rows(model_id: str, settings: dict[str, float], at: Where) -> list[MetricRow]:
    """One ``setting.<name>`` row per numeric setting of the run (under the baseline's id): the seed,
    replicates and confidence every interval of the run was computed with, stored beside them."""
    return [at.row(model_id, f"{SETTING}{name}", float(v), method="setting") for name, v in settings.items()]


def coverage_rows(model_id: str, *, scored: int, asked: int, at: Where) -> list[MetricRow]:
    """How many of the ``asked`` picks of the role ``model_id`` scored (``picks.scored``, with
    ``picks.asked`` beside it): the run's picks are those every model scored, so one model without
    inputs for some picks shrinks them for all, and the report says so."""
    return [
        at.row(model_id, "picks.scored", float(scored), method="coverage"),
        at.row(model_id, "picks.asked", float(asked), method="coverage"),
    ]


def overlap_rows(
    model_id: str, *, fitted: int | None, early_stopping: int | None, at: Where
) -> list[MetricRow]:
    """How many of the evaluated picks ``model_id`` was fitted and early-stopped on (None, method
    ``unknown``: its checkpoint recorded no training picks)."""
    method = "recorded" if fitted is not None and early_stopping is not None else "unknown"
    seen = None if fitted is None or early_stopping is None else fitted + early_stopping
    return [
        at.row(model_id, f"{OVERLAP}seen", None if seen is None else float(seen), method=method),
        at.row(model_id, f"{OVERLAP}fitted", None if fitted is None else float(fitted), method=method),
        at.row(
            model_id,
            f"{OVERLAP}early_stopping",
            None if early_stopping is None else float(early_stopping),
            method=method,
        ),
    ]


@dataclass(frozen=True)
class MetricRow:
    model_id: str
    metric: str
    value: float | None
    low: float | None = None
    high: float | None = None
    method: str = "point"
    slice_column: str = ""
    slice_value: str = ""
    n: int = 0
    n_success: int = 0
    n_failure: int = 0


@dataclass(frozen=True)
class Where:
    """Which picks a row was computed on: a slice (or all picks) and its counts."""

    n: int
    n_success: int
    n_failure: int
    slice_column: str = ""
    slice_value: str = ""

    def row(
        self,
        model_id: str,
        metric: str,
        value: float | None,
        low: float | None = None,
        high: float | None = None,
        method: str = "point",
    ) -> MetricRow:
        return MetricRow(
            model_id,
            metric,
            _num(value),
            _num(low),
            _num(high),
            method,
            self.slice_column,
            self.slice_value,
            self.n,
            self.n_success,
            self.n_failure,
        )


@dataclass(frozen=True)
class Picks:
    """The evaluated picks, in one order for every model."""

    pick_ids: list[str]
    labels: NDArray[np.bool_]
    outcomes: NDArray[np.int64]
    scenes: NDArray[np.str_]

    @property
    def counts(self) -> Where:
        n_success = int(self.labels.sum())
        return Where(int(self.labels.size), n_success, int(self.labels.size) - n_success)


def _num(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _point_rows(model_id: str, name: str, point: OperatingPoint, where: Where) -> list[MetricRow]:
    values = {
        "threshold": point.threshold,
        "acceptance": point.acceptance,
        "tp": point.tp,
        "fp": point.fp,
        "tn": point.tn,
        "fn": point.fn,
        "tpr": point.tpr,
        "fpr": point.fpr,
        "precision": point.precision,
        "failure_rate": 1.0 - point.precision,
    }
    return [
        where.row(model_id, f"{name}.{key}", float(v), method="operating_point") for key, v in values.items()
    ]


def model_rows(
    model_id: str,
    scores: NDArray[np.float64],
    picks: Picks,
    *,
    probability: bool,
    acceptance: float,
    max_fpr: float,
    n_replicates: int,
    seed: int,
    confidence: float,
) -> list[MetricRow]:
    """AUC (DeLong and scene bootstrap), average precision, calibration (probabilities only) and the
    operating points of one model on all evaluated picks."""
    y, at = picks.labels, picks.counts
    d = delong(y, scores, confidence=confidence)
    boot = scene_bootstrap_auc(
        y, scores, groups=picks.scenes, n_replicates=n_replicates, seed=seed, confidence=confidence
    )
    rows = [
        at.row(model_id, "auc", d.auc, d.low, d.high, "delong"),
        at.row(model_id, "auc", boot.estimate, boot.low, boot.high, "scene_bootstrap"),
        # DeLong's variances, so that a report can compute the power of a comparison from stored rows
        at.row(model_id, "auc_variance", d.variance, method="delong"),
        at.row(model_id, "average_precision", average_precision_score(y, scores)),
    ]
    if probability:
        rows += [
            at.row(model_id, "brier", brier_score_loss(y, scores)),
            at.row(model_id, "log_loss", log_loss(y, scores)),
            at.row(model_id, "ece", expected_calibration_error(y, scores), method="uniform_10_bins"),
        ]
    rows += curve_rows(
        model_id,
        scores,
        picks,
        probability=probability,
        n_replicates=n_replicates,
        seed=seed,
        confidence=confidence,
    )
    point = threshold_at_acceptance(y, scores, acceptance)
    rows += _point_rows(model_id, "at_baseline_acceptance", point, at)
    rows += _point_rows(model_id, "at_fpr", threshold_at_fpr(y, scores, max_fpr), at)
    rows += _point_rows(model_id, "youden", threshold_youden(y, scores), at)
    return rows


def curve_rows(
    model_id: str,
    scores: NDArray[np.float64],
    picks: Picks,
    *,
    probability: bool,
    n_replicates: int,
    seed: int,
    confidence: float,
) -> list[MetricRow]:
    """The ROC curve (``roc.tpr`` by ``fpr``), the precision-recall curve (``pr.precision`` by
    ``recall``) and, for probabilities, the reliability curve (``calibration.observed`` and
    ``calibration.predicted`` by ``probability_bin``), each with its scene-bootstrap band: what a
    report draws, so it never needs the scores."""
    at = picks.counts
    roc, pr = curve_bands(
        picks.labels, scores, groups=picks.scenes, n_replicates=n_replicates, seed=seed, confidence=confidence
    )
    rows = []
    for name, column, band in (("roc.tpr", "fpr", roc), ("pr.precision", "recall", pr)):
        for k, x in enumerate(band.grid.tolist()):
            where = replace(at, slice_column=column, slice_value=f"{x:.3f}")
            value, low, high = (float(band.estimate[k]), float(band.low[k]), float(band.high[k]))
            rows.append(where.row(model_id, name, value, low, high, "scene_bootstrap"))
    if not probability:
        return rows
    reliability = reliability_band(
        picks.labels, scores, groups=picks.scenes, n_replicates=n_replicates, seed=seed, confidence=confidence
    )
    for k, b in enumerate(reliability.bins.tolist()):
        n = int(reliability.count[k])
        wins = round(float(reliability.observed[k]) * n)
        where = Where(n, wins, n - wins, "probability_bin", f"{b / 10:.1f}")
        observed = (float(reliability.observed[k]), float(reliability.low[k]), float(reliability.high[k]))
        rows.append(where.row(model_id, "calibration.observed", *observed, method="scene_bootstrap"))
        rows.append(where.row(model_id, "calibration.predicted", float(reliability.predicted[k])))
    return rows


def pair_rows(
    model_id: str,
    scores: NDArray[np.float64],
    baseline: NDArray[np.float64],
    picks: Picks,
    *,
    acceptance_grid: NDArray[np.float64],
    n_replicates: int,
    seed: int,
    confidence: float,
) -> tuple[list[MetricRow], FailureBreakdown]:
    """The model against the baseline on the same picks: DeLong's paired test, the paired scene
    bootstrap of the AUC difference, and the failure breakdown on ``acceptance_grid``."""
    y, at = picks.labels, picks.counts
    test = delong_test(y, scores, baseline, confidence=confidence)
    boot = scene_bootstrap_auc_difference(
        y, scores, baseline, groups=picks.scenes, n_replicates=n_replicates, seed=seed, confidence=confidence
    )
    rows = [
        at.row(model_id, "auc_difference", test.difference, test.low, test.high, "delong_paired"),
        at.row(model_id, "delong_p", test.p_value, method="delong_paired"),
        at.row(model_id, "auc_difference_variance", test.variance, method="delong_paired"),
        at.row(model_id, "auc_difference", boot.estimate, boot.low, boot.high, "scene_bootstrap_paired"),
    ]
    breakdown = failure_breakdown(
        picks.outcomes,
        scores,
        baseline,
        groups=picks.scenes,
        acceptance=acceptance_grid,
        n_replicates=n_replicates,
        seed=seed,
        confidence=confidence,
    )
    rows += breakdown_rows(model_id, breakdown, at, side="model")
    return rows, breakdown


def breakdown_rows(model_id: str, breakdown: FailureBreakdown, at: Where, *, side: str) -> list[MetricRow]:
    """Failure rates among accepted picks per acceptance rate and code (``side`` "model" adds the
    relative change against the baseline; "baseline" gives the baseline's own rates)."""
    rates = breakdown.model_rate if side == "model" else breakdown.baseline_rate
    realised = breakdown.model_acceptance if side == "model" else breakdown.baseline_acceptance
    change = breakdown.relative_change
    rows = []
    for k, rate in enumerate(breakdown.acceptance.tolist()):
        where = replace(at, slice_column="acceptance", slice_value=f"{rate:.4f}")
        rows.append(where.row(model_id, "realised_acceptance", float(realised[k])))
        # The sum of the code rates is the failure rate among accepted picks (no interval: the codes'
        # intervals do not add up).
        estimate = rates.estimate[k]
        total = float(np.nansum(estimate)) if np.isfinite(estimate).any() else math.nan
        rows.append(where.row(model_id, "failure_rate.all", total))
        for c, code in enumerate(breakdown.codes):
            rows.append(
                where.row(
                    model_id,
                    f"failure_rate.{code}",
                    float(rates.estimate[k, c]),
                    float(rates.low[k, c]),
                    float(rates.high[k, c]),
                    "scene_bootstrap",
                )
            )
            if side == "model":
                rows.append(
                    where.row(
                        model_id,
                        f"failure_rate_change.{code}",
                        float(change.estimate[k, c]),
                        float(change.low[k, c]),
                        float(change.high[k, c]),
                        "scene_bootstrap",
                    )
                )
    return rows


def slice_rows(
    model_id: str,
    column: str,
    values: NDArray[np.str_],
    scores: NDArray[np.float64],
    baseline: NDArray[np.float64] | None,
    picks: Picks,
    *,
    min_positives: int,
    min_negatives: int,
    confidence: float,
) -> list[MetricRow]:
    """AUC per slice value (DeLong), and its paired difference to the baseline; a slice with too few
    successes or failures gets a ``too_small`` row without numbers."""
    rows = []
    results = slice_metrics(
        picks.labels,
        scores,
        values,
        min_positives=min_positives,
        min_negatives=min_negatives,
        confidence=confidence,
    )
    for result in results:
        where = Where(result.n, result.n_success, result.n_failure, column, str(result.value))
        if result.status == "too_small":
            rows.append(where.row(model_id, "auc", None, method="too_small"))
            continue
        rows.append(where.row(model_id, "auc", result.auc, result.low, result.high, "delong"))
        if baseline is not None:
            members = values == result.value
            test = delong_test(
                picks.labels[members], scores[members], baseline[members], confidence=confidence
            )
            rows.append(
                where.row(model_id, "auc_difference", test.difference, test.low, test.high, "delong_paired")
            )
            rows.append(where.row(model_id, "delong_p", test.p_value, method="delong_paired"))
    return rows
