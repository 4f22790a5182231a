"""Scene (group) bootstrap of any metric, and the percentile and BCa intervals of all bootstraps here.

A replicate draws G groups with replacement out of the G groups and keeps every pick of each drawn
group (see :mod:`pickeval.metrics.resample`), so the within-scene correlation of picks carries
into the interval. :func:`scene_bootstrap` calls the metric once per replicate; for the AUC and the
difference of two AUCs, :mod:`pickeval.metrics.auc_bootstrap` computes all replicates without
re-sorting and is orders of magnitude faster.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from statistics import NormalDist
from typing import TYPE_CHECKING, Literal

import numpy as np

from pickeval.metrics._checks import confidence_level, group_codes
from pickeval.metrics.errors import MetricError
from pickeval.metrics.resample import check_replicates, scene_resample_counts

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike, NDArray

IntervalMethod = Literal["percentile", "bca"]

# Above this many groups the BCa acceleration of a generic metric comes from deleting blocks of
# groups (delete-a-block jackknife) rather than one group at a time: G metric calls would be slow.
DEFAULT_MAX_JACKKNIFE_GROUPS = 1000


@dataclass(frozen=True)
class BootstrapInterval:
    """A metric on the full data and its scene-bootstrap interval."""

    estimate: float
    low: float
    high: float
    method: IntervalMethod
    confidence: float
    n_replicates: int  # replicates that produced a value (see ``replicates``)
    n_groups: int
    replicates: NDArray[np.float64] = field(repr=False, compare=False)


def check_method(method: str) -> IntervalMethod:
    if method == "percentile":
        return "percentile"
    if method == "bca":
        return "bca"
    msg = f"method must be 'percentile' or 'bca', got {method!r}"
    raise MetricError(msg)


def percentile_interval(replicates: NDArray[np.float64], confidence: float) -> tuple[float, float]:
    alpha = 1.0 - confidence
    low, high = np.quantile(replicates, [alpha / 2.0, 1.0 - alpha / 2.0])
    return float(low), float(high)


def bca_interval(
    estimate: float, replicates: NDArray[np.float64], jackknife: NDArray[np.float64], confidence: float
) -> tuple[float, float]:
    """Efron's bias-corrected and accelerated interval; ``jackknife`` holds the leave-out estimates.

    The bias correction counts replicates equal to the estimate one half, so a metric whose
    replicates often tie the estimate (few groups, discrete metrics) is not pushed to one side.
    """
    normal = NormalDist()
    n = replicates.size
    below = np.count_nonzero(replicates < estimate) + 0.5 * np.count_nonzero(replicates == estimate)
    # Kept inside (0, 1): with every replicate on one side the correction would be infinite.
    share_below = min(max(below / n, 0.5 / n), 1.0 - 0.5 / n)
    z0 = normal.inv_cdf(share_below)
    jack = jackknife[np.isfinite(jackknife)]
    # Equal leave-out estimates have no spread, but their float mean can differ from them in the
    # last bit: deviations of 1e-16 alone would give an acceleration of 1 / (2 sqrt(n)).
    deviations = jack.mean() - jack if jack.size and jack.min() != jack.max() else np.zeros(1)
    spread = float(np.sum(deviations**2))
    acceleration = float(np.sum(deviations**3)) / (6.0 * spread**1.5) if spread > 0.0 else 0.0
    alpha = 1.0 - confidence
    levels = []
    for z_alpha in (normal.inv_cdf(alpha / 2.0), normal.inv_cdf(1.0 - alpha / 2.0)):
        shifted = z0 + z_alpha
        levels.append(normal.cdf(z0 + shifted / (1.0 - acceleration * shifted)))
    low, high = np.quantile(replicates, levels)
    return float(low), float(high)


def summarise(
    estimate: float,
    replicates: NDArray[np.float64],
    *,
    jackknife: NDArray[np.float64] | None,
    method: IntervalMethod,
    confidence: float,
    n_groups: int,
) -> BootstrapInterval:
    """The interval of finite replicates; replicates where the metric is undefined (NaN) are dropped."""
    finite = replicates[np.isfinite(replicates)]
    if finite.size < 2:
        msg = (
            f"only {finite.size} of {replicates.size} replicates gave a finite value; the groups are too "
            "few or too unbalanced for a bootstrap"
        )
        raise MetricError(msg)
    if method == "bca":
        if jackknife is None:  # pragma: no cover - callers always pass it for bca
            msg = "bca needs jackknife estimates"
            raise MetricError(msg)
        low, high = bca_interval(estimate, finite, jackknife, confidence)
    else:
        low, high = percentile_interval(finite, confidence)
    return BootstrapInterval(
        estimate=estimate,
        low=low,
        high=high,
        method=method,
        confidence=confidence,
        n_replicates=int(finite.size),
        n_groups=n_groups,
        replicates=replicates,
    )


class GroupedPicks:
    """Picks ordered by group, to gather the picks of a multiset of groups quickly."""

    def __init__(self, codes: NDArray[np.intp], n_groups: int) -> None:
        self.order = np.argsort(codes, kind="stable")
        self.sizes = np.bincount(codes, minlength=n_groups)
        self.starts = np.concatenate(([0], np.cumsum(self.sizes)[:-1]))

    def picks_of(self, group_counts: NDArray[np.integer]) -> NDArray[np.intp]:
        """Indices of all picks of each group, repeated as often as the group is counted."""
        drawn = np.repeat(np.arange(group_counts.size), group_counts)
        sizes = self.sizes[drawn]
        offsets = np.repeat(np.cumsum(sizes) - sizes, sizes)
        within = np.arange(int(sizes.sum())) - offsets
        picks: NDArray[np.intp] = self.order[np.repeat(self.starts[drawn], sizes) + within]
        return picks


def scene_bootstrap(
    metric: Callable[[NDArray[np.generic], NDArray[np.generic]], float],
    y_true: ArrayLike,
    y_score: ArrayLike,
    *,
    groups: ArrayLike,
    n_replicates: int = 1000,
    seed: int | None = None,
    method: IntervalMethod = "percentile",
    confidence: float = 0.95,
    max_jackknife_groups: int = DEFAULT_MAX_JACKKNIFE_GROUPS,
) -> BootstrapInterval:
    """Scene-bootstrap interval of ``metric(y_true, y_score)``, resampling whole groups.

    ``metric`` receives the picks of each replicate (a group drawn twice contributes its picks
    twice); a replicate where it returns NaN is dropped. ``bca`` needs a jackknife: one metric call
    per group left out, or, above ``max_jackknife_groups`` groups, per block of groups left out
    (groups in sorted label order cut into that many contiguous blocks).
    """
    y = np.asarray(y_true)
    s = np.asarray(y_score)
    if y.ndim != 1 or s.shape[:1] != y.shape:
        msg = f"y_true and y_score must have one entry per pick, got shapes {y.shape} and {s.shape}"
        raise MetricError(msg)
    method = check_method(method)
    confidence = confidence_level(confidence)
    n_replicates = check_replicates(n_replicates)
    codes, n_groups = group_codes(groups, y.size)
    picks = GroupedPicks(codes, n_groups)
    counts = scene_resample_counts(n_groups, n_replicates=n_replicates, seed=seed)
    replicates = np.empty(n_replicates)
    for r in range(n_replicates):
        idx = picks.picks_of(counts[r])
        replicates[r] = metric(y[idx], s[idx])
    jackknife = None
    if method == "bca":
        n_blocks = min(n_groups, max_jackknife_groups)
        block_of_group = np.arange(n_groups) * n_blocks // n_groups
        jackknife = np.empty(n_blocks)
        for b in range(n_blocks):
            kept = np.flatnonzero(block_of_group[codes] != b)
            jackknife[b] = metric(y[kept], s[kept]) if kept.size else math.nan
    return summarise(
        float(metric(y, s)),
        replicates,
        jackknife=jackknife,
        method=method,
        confidence=confidence,
        n_groups=n_groups,
    )
