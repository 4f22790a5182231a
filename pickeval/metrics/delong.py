"""DeLong's variance of ROC AUCs and the paired test of two AUCs on the same picks.

DeLong, DeLong & Clarke-Pearson (1988) estimate the covariance of correlated AUCs from each pick's
structural component (the share of the other class it out-ranks). Sun & Xu (2014) compute those
components from three midrank passes per score, O(n log n) instead of O(m n). The conventions are
those of R's pROC (sample covariances with n - 1 denominators, normal intervals clipped to [0, 1]),
whose published values the tests reproduce.

These intervals treat picks as independent; when picks of one scene are correlated, prefer the
scene bootstrap of :mod:`pickeval.metrics.bootstrap`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics._checks import binary_labels, confidence_level, finite_scores
from pickeval.metrics.errors import MetricError
from pickeval.metrics.ranking import midranks

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class AucCovariance:
    """AUCs of k scores on the same picks and DeLong's k x k covariance matrix of them."""

    aucs: NDArray[np.float64]
    covariance: NDArray[np.float64]
    n_positive: int
    n_negative: int


@dataclass(frozen=True)
class DelongResult:
    """One AUC with DeLong's variance and normal confidence interval (clipped to [0, 1])."""

    auc: float
    variance: float
    low: float
    high: float
    confidence: float
    n_positive: int
    n_negative: int

    @property
    def std_error(self) -> float:
        return math.sqrt(self.variance)


@dataclass(frozen=True)
class DelongTestResult:
    """Paired DeLong test of AUC(score 1) - AUC(score 2) on the same picks."""

    auc1: float
    auc2: float
    difference: float
    variance: float
    z: float
    p_value: float
    low: float
    high: float
    confidence: float


def _normal_quantile(confidence: float) -> float:
    return NormalDist().inv_cdf(0.5 + confidence_level(confidence) / 2.0)


def delong_covariance(y_true: ArrayLike, y_scores: ArrayLike) -> AucCovariance:
    """AUCs and their DeLong covariance for ``y_scores`` of shape (k, n): k scores of the same n picks.

    A one-dimensional ``y_scores`` is one score (k = 1).
    """
    y = binary_labels(y_true)
    scores = np.asarray(y_scores, dtype=np.float64)
    if scores.ndim == 1:
        scores = scores[np.newaxis, :]
    if scores.ndim != 2:
        msg = f"y_scores must have shape (k, n) with one row per score, got shape {scores.shape}"
        raise MetricError(msg)
    rows = [finite_scores(row, y.size, name=f"y_scores[{i}]") for i, row in enumerate(scores)]
    n_pos = int(np.count_nonzero(y))
    n_neg = y.size - n_pos
    if min(n_pos, n_neg) < 2:
        msg = (
            f"y_true has {n_pos} successes and {n_neg} failures; DeLong's variance needs at least two of each"
        )
        raise MetricError(msg)
    k = len(rows)
    # Structural components: for each success, the share of failures it out-ranks (ties one half),
    # and for each failure, the share of successes that out-rank it.
    success_components = np.empty((k, n_pos))
    failure_components = np.empty((k, n_neg))
    aucs = np.empty(k)
    for i, s in enumerate(rows):
        pos, neg = s[y], s[~y]
        rank_all = midranks(np.concatenate((pos, neg)))
        rank_in_pos = midranks(pos)
        rank_in_neg = midranks(neg)
        success_components[i] = (rank_all[:n_pos] - rank_in_pos) / n_neg
        failure_components[i] = 1.0 - (rank_all[n_pos:] - rank_in_neg) / n_pos
        aucs[i] = success_components[i].mean()
    covariance = (
        np.atleast_2d(np.cov(success_components)) / n_pos + np.atleast_2d(np.cov(failure_components)) / n_neg
    )
    return AucCovariance(aucs=aucs, covariance=covariance, n_positive=n_pos, n_negative=n_neg)


def delong(y_true: ArrayLike, y_score: ArrayLike, *, confidence: float = 0.95) -> DelongResult:
    """AUC of one score with DeLong's variance and the interval ``auc ± z·se``, clipped to [0, 1]."""
    z = _normal_quantile(confidence)
    result = delong_covariance(y_true, y_score)
    auc = float(result.aucs[0])
    variance = float(result.covariance[0, 0])
    half_width = z * math.sqrt(variance)
    return DelongResult(
        auc=auc,
        variance=variance,
        low=max(0.0, auc - half_width),
        high=min(1.0, auc + half_width),
        confidence=confidence,
        n_positive=result.n_positive,
        n_negative=result.n_negative,
    )


def delong_test(
    y_true: ArrayLike, y_score1: ArrayLike, y_score2: ArrayLike, *, confidence: float = 0.95
) -> DelongTestResult:
    """Paired two-sided test of AUC(``y_score1``) = AUC(``y_score2``) on the same picks.

    ``z = (auc1 - auc2) / sqrt(var1 + var2 - 2 cov)``, ``p = 2 Φ(-|z|)``; the interval of the
    difference is ``difference ± z_conf·se`` clipped to [-1, 1]. When the difference has zero
    variance (e.g. two scores ranking the picks alike) z is 0 and p is 1 if the AUCs are equal,
    and z is ±inf and p is 0 otherwise.
    """
    z_conf = _normal_quantile(confidence)
    y = binary_labels(y_true)
    s1 = finite_scores(y_score1, y.size, name="y_score1")
    s2 = finite_scores(y_score2, y.size, name="y_score2")
    result = delong_covariance(y, np.stack((s1, s2)))
    auc1, auc2 = (float(a) for a in result.aucs)
    cov = result.covariance
    difference = auc1 - auc2
    # Clamped at 0: rounding can leave a tiny negative variance for near-identical scores.
    variance = max(0.0, float(cov[0, 0] + cov[1, 1] - 2.0 * cov[0, 1]))
    if variance > 0.0:
        z = difference / math.sqrt(variance)
    else:
        z = 0.0 if difference == 0.0 else math.copysign(math.inf, difference)
    p_value = math.erfc(abs(z) / math.sqrt(2.0))
    half_width = z_conf * math.sqrt(variance)
    return DelongTestResult(
        auc1=auc1,
        auc2=auc2,
        difference=difference,
        variance=variance,
        z=z,
        p_value=p_value,
        low=max(-1.0, difference - half_width),
        high=min(1.0, difference + half_width),
        confidence=confidence,
    )
