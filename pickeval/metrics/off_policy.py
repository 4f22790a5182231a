"""Off-policy estimates: how a target policy would have done as the picker, from exploration logs.

Each logged scene offers candidates; the logging policy executed one with a known propensity ``p`` and
observed a reward ``r`` (success, or a failure code's indicator: one call per rate). The target
policy gives each candidate a probability ``pi`` (a deterministic target puts 1 on its choice); a
reward model predicts ``q`` per candidate. With ``w = pi(logged) / p`` the importance weight,
``q_logged`` the prediction for the logged candidate and ``dm = sum_a pi(a) q(a)`` per scene:

- ``ips``: mean of ``w r`` (unbiased where the log gives the target's choices support);
- ``snips``: ``sum w r / sum w`` (self-normalised: bounded by the rewards, slightly biased);
- ``dm``: mean of ``dm`` (the direct method: only as good as the reward model);
- ``dr``: mean of ``dm + w (r - q_logged)`` (doubly robust: unbiased if either ``p`` or ``q`` is right);
- ``switch_dr``: ``dr`` whose correction is dropped where ``w > switch_tau`` (the form of Open Bandit
  Pipeline's ``SwitchDoublyRobust``: at ``tau = inf`` it is ``dr``, at ``tau = 0`` it is ``dm``);
- ``dr_shrinkage``: ``dr`` with the optimistic shrinkage of Su et al. (2020), weight
  ``lambda w / (w^2 + lambda)`` (``lambda = inf``: ``dr``; ``lambda = 0``: ``dm``).

Both thresholds default to infinity, as in Open Bandit Pipeline: a threshold chosen on the data
being evaluated is a tuned estimator. Intervals come from a block bootstrap over groups (totes:
consecutive scenes share a tote and its items), with the draws of :mod:`pickeval.metrics.resample`;
every estimator is a ratio of per-scene sums, so all replicates are one matrix product of the draw
counts with per-group sums. An estimate is ``too_few`` when fewer than ``min_matches`` scenes carry
weight (for a deterministic target: where its choice is the logged one), when the weights' effective
sample size is below ``min_effective_sample_size`` (120 matches whose weights make 11 scenes' worth
of evidence give a bootstrap of 11 scenes, whatever the matches count), or its interval is wider
than ``max_interval_width``: its numbers are kept for diagnosis, a report says "too few to tell".
The default of 30 effective scenes is the usual floor below which a percentile bootstrap of a mean
undercovers: a convention, not a value fitted to any study's numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np

from pickeval.metrics._checks import confidence_level, group_codes
from pickeval.metrics.bootstrap import percentile_interval
from pickeval.metrics.errors import MetricError
from pickeval.metrics.off_policy_inputs import (
    LoggedBandit,
    check_candidates,
    check_logged,
    check_offsets,
    check_target,
)
from pickeval.metrics.resample import block_counts, check_replicates, iter_blocks

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike, NDArray

EstimatorName = Literal["ips", "snips", "dm", "dr", "switch_dr", "dr_shrinkage"]
ESTIMATORS: tuple[EstimatorName, ...] = ("ips", "snips", "dm", "dr", "switch_dr", "dr_shrinkage")
_NEEDS_REWARD_MODEL = frozenset({"dm", "dr", "switch_dr", "dr_shrinkage"})
EstimateStatus = Literal["ok", "too_few"]

# Columns of the per-group sums; each estimator is (numerator column) / (denominator column).
_COUNT, _WEIGHT, _IPS, _DM, _DR, _SWITCH, _SHRINK = range(7)
_RATIO: dict[EstimatorName, tuple[int, int]] = {
    "ips": (_IPS, _COUNT),
    "snips": (_IPS, _WEIGHT),
    "dm": (_DM, _COUNT),
    "dr": (_DR, _COUNT),
    "switch_dr": (_SWITCH, _COUNT),
    "dr_shrinkage": (_SHRINK, _COUNT),
}
# Blocks of draws (8 replicates each) per matrix product, as in the failure breakdown.
_BLOCKS_PER_PRODUCT = 8


@dataclass(frozen=True)
class OffPolicyEstimate:
    """One estimator's value of the target policy, its block-bootstrap interval and its support.

    ``effective_sample_size`` is ``(sum w)^2 / sum w^2`` of the importance weights (the same for every
    estimator: how many scenes' worth of evidence the log holds about the target); ``matches`` counts
    the scenes whose logged candidate has a target probability above 0. ``reason`` says why an
    estimate is ``too_few`` (empty when ``ok``).
    """

    estimator: EstimatorName
    estimate: float
    low: float
    high: float
    status: EstimateStatus
    reason: str
    effective_sample_size: float
    matches: int
    replicates: NDArray[np.float64] = field(repr=False, compare=False)


@dataclass(frozen=True)
class OffPolicyEvaluation:
    """The requested estimators on one log and one target, sharing the same bootstrap draws."""

    estimates: tuple[OffPolicyEstimate, ...]
    n_scenes: int
    n_groups: int
    n_replicates: int
    confidence: float
    switch_tau: float
    shrinkage_lambda: float
    min_matches: int
    max_interval_width: float
    min_effective_sample_size: float = 30.0

    def __getitem__(self, name: str) -> OffPolicyEstimate:
        for estimate in self.estimates:
            if estimate.estimator == name:
                return estimate
        msg = f"no estimator {name!r} in this evaluation; it holds {[e.estimator for e in self.estimates]}"
        raise MetricError(msg)


def argmax_target(scores: ArrayLike, scene_offsets: ArrayLike) -> NDArray[np.float64]:
    """Target probabilities of the deterministic policy that picks each scene's top-scored candidate.

    Probability 1 on the highest score of each scene (the first of tied ones), 0 elsewhere.
    """
    offsets = check_offsets(scene_offsets)
    s = check_candidates(scores, offsets, "scores")
    sizes = np.diff(offsets)
    scene = np.repeat(np.arange(sizes.size), sizes)
    # Sort by scene, then by descending score; stable, so the first of tied candidates comes first.
    order = np.lexsort((-s, scene))
    prob = np.zeros(s.size)
    prob[order[offsets[:-1]]] = 1.0
    return prob


def _check_estimators(estimators: Sequence[str]) -> tuple[EstimatorName, ...]:
    chosen: list[EstimatorName] = []
    for name in estimators:
        known = [e for e in ESTIMATORS if e == name]
        if not known:
            msg = f"estimators holds {name!r}; choose from {list(ESTIMATORS)}"
            raise MetricError(msg)
        if known[0] not in chosen:
            chosen.append(known[0])
    if not chosen:
        msg = f"estimators is empty; choose from {list(ESTIMATORS)}"
        raise MetricError(msg)
    return tuple(chosen)


def _check_threshold(value: float, name: str) -> float:
    if not value >= 0.0:  # NaN fails too
        msg = f"{name} must be >= 0 (math.inf keeps every correction), got {value}"
        raise MetricError(msg)
    return float(value)


def _scene_terms(
    log: LoggedBandit,
    target: NDArray[np.float64],
    reward_model: NDArray[np.float64] | None,
    *,
    switch_tau: float,
    shrinkage_lambda: float,
) -> NDArray[np.float64]:
    """Per scene the seven summed quantities (count, w, w r, dm, dr, switch-dr, shrunk dr), shape (S, 7)."""
    w = target[log.logged] / log.propensity
    terms = np.zeros((log.n_scenes, 7))
    terms[:, _COUNT] = 1.0
    terms[:, _WEIGHT] = w
    terms[:, _IPS] = w * log.reward
    if reward_model is not None:
        dm = np.add.reduceat(target * reward_model, log.offsets[:-1])
        residual = log.reward - reward_model[log.logged]
        terms[:, _DM] = dm
        terms[:, _DR] = dm + w * residual
        terms[:, _SWITCH] = dm + np.where(w <= switch_tau, w, 0.0) * residual
        if math.isinf(shrinkage_lambda):
            shrunk = w
        elif shrinkage_lambda == 0.0:
            shrunk = np.zeros_like(w)
        else:
            shrunk = shrinkage_lambda * w / (w * w + shrinkage_lambda)
        terms[:, _SHRINK] = dm + shrunk * residual
    return terms


def _replicate_sums(
    group_sums: NDArray[np.float64], n_groups: int, *, n_replicates: int, seed: int | None
) -> NDArray[np.float64]:
    """Column sums of every bootstrap replicate, shape (n_replicates, columns)."""
    out = np.empty((n_replicates, group_sums.shape[1]))
    blocks = list(iter_blocks(seed, n_groups, n_replicates))
    for start in range(0, len(blocks), _BLOCKS_PER_PRODUCT):
        batch = blocks[start : start + _BLOCKS_PER_PRODUCT]
        counts = np.concatenate([block_counts(child, n_groups, rows) for _, child, rows in batch])
        first = batch[0][0]
        out[first : first + counts.shape[0]] = counts.astype(np.float64) @ group_sums
    return out


def _ratio(sums: NDArray[np.float64], columns: tuple[int, int]) -> NDArray[np.float64]:
    numerator, denominator = columns
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio: NDArray[np.float64] = sums[..., numerator] / sums[..., denominator]
    return np.where(np.isfinite(ratio), ratio, np.nan)


def off_policy_estimates(
    scene_offsets: ArrayLike,
    logged_action: ArrayLike,
    propensity: ArrayLike,
    reward: ArrayLike,
    target_prob: ArrayLike,
    *,
    groups: ArrayLike,
    reward_model: ArrayLike | None = None,
    estimators: Sequence[str] = ESTIMATORS,
    switch_tau: float = math.inf,
    shrinkage_lambda: float = math.inf,
    n_replicates: int = 1000,
    seed: int | None = None,
    confidence: float = 0.95,
    min_matches: int = 10,
    max_interval_width: float = 0.2,
    min_effective_sample_size: float = 30.0,
) -> OffPolicyEvaluation:
    """The value of a target policy by each of ``estimators``, with block-bootstrap percentile intervals.

    ``scene_offsets`` (S + 1 integers) cut the flat per-candidate arrays ``target_prob`` and
    ``reward_model`` into scenes; ``logged_action`` (index within the scene), ``propensity``,
    ``reward`` and ``groups`` (tote ids) have one entry per scene. ``reward_model`` is needed by
    ``dm`` and every doubly robust estimator; leave those out of ``estimators`` without one.
    """
    chosen = _check_estimators(estimators)
    offsets = check_offsets(scene_offsets)
    log = check_logged(offsets, logged_action, propensity, reward)
    target = check_target(target_prob, offsets)
    needs_model = sorted(_NEEDS_REWARD_MODEL.intersection(chosen))
    if reward_model is None and needs_model:
        msg = (
            f"reward_model is missing but {needs_model} need one prediction per candidate; pass reward_model"
        )
        raise MetricError(msg)
    model = None if reward_model is None else check_candidates(reward_model, offsets, "reward_model")
    switch_tau = _check_threshold(switch_tau, "switch_tau")
    shrinkage_lambda = _check_threshold(shrinkage_lambda, "shrinkage_lambda")
    confidence = confidence_level(confidence)
    n_replicates = check_replicates(n_replicates)
    if min_matches < 0:
        msg = f"min_matches must be >= 0, got {min_matches}"
        raise MetricError(msg)
    if not min_effective_sample_size >= 0.0:
        msg = f"min_effective_sample_size must be >= 0, got {min_effective_sample_size}"
        raise MetricError(msg)
    if not max_interval_width > 0.0:
        msg = f"max_interval_width must be > 0 (math.inf: never too wide), got {max_interval_width}"
        raise MetricError(msg)
    group_labels = np.asarray(groups)
    if group_labels.shape != (log.n_scenes,):
        msg = f"groups has shape {group_labels.shape} for {log.n_scenes} scenes; pass one tote id per scene"
        raise MetricError(msg)
    codes, n_groups = group_codes(group_labels, log.n_scenes)

    terms = _scene_terms(log, target, model, switch_tau=switch_tau, shrinkage_lambda=shrinkage_lambda)
    columns = [np.bincount(codes, weights=terms[:, c], minlength=n_groups) for c in range(terms.shape[1])]
    group_sums = np.stack(columns, axis=1).astype(np.float64, copy=False)
    totals = terms.sum(axis=0)
    replicate_sums = _replicate_sums(group_sums, n_groups, n_replicates=n_replicates, seed=seed)

    w = terms[:, _WEIGHT]
    squares = float(np.dot(w, w))
    ess = float(totals[_WEIGHT]) ** 2 / squares if squares > 0.0 else 0.0
    matches = int(np.count_nonzero(w > 0.0))
    results = []
    for name in chosen:
        estimate = float(_ratio(totals, _RATIO[name]))
        replicates = _ratio(replicate_sums, _RATIO[name])
        finite = replicates[np.isfinite(replicates)]
        low, high = percentile_interval(finite, confidence) if finite.size >= 2 else (math.nan, math.nan)
        reason = ""
        if matches < min_matches:
            reason = f"{matches} matching scenes, fewer than min_matches={min_matches}"
        elif ess < min_effective_sample_size:
            reason = (
                f"effective sample size {ess:.3g} of {matches} matching scenes, fewer than "
                f"min_effective_sample_size={min_effective_sample_size:g}"
            )
        elif not math.isfinite(high - low):
            reason = f"only {finite.size} of {n_replicates} replicates gave a value"
        elif high - low > max_interval_width:
            reason = f"interval width {high - low:.3g} exceeds max_interval_width={max_interval_width}"
        results.append(
            OffPolicyEstimate(
                estimator=name,
                estimate=estimate,
                low=low,
                high=high,
                status="too_few" if reason else "ok",
                reason=reason,
                effective_sample_size=ess,
                matches=matches,
                replicates=replicates,
            )
        )
    return OffPolicyEvaluation(
        estimates=tuple(results),
        n_scenes=log.n_scenes,
        n_groups=n_groups,
        n_replicates=n_replicates,
        confidence=confidence,
        switch_tau=switch_tau,
        shrinkage_lambda=shrinkage_lambda,
        min_matches=min_matches,
        max_interval_width=max_interval_width,
        min_effective_sample_size=min_effective_sample_size,
    )
