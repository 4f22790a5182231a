"""How much exploration a decision needs: logged scenes to see a change of a rate with a given power.

An off-policy estimate of a target policy's rate (success, or one failure code) from a log of ``n``
scenes is as precise as an on-policy mean over its effective sample size ``ESS = (sum w)^2 / sum w^2``
(Kish), the importance weights ``w = pi / p`` of the logged picks. Per logged scene the log holds
``ess_per_scene = ESS / n = 1 / E[sum_a pi(a)^2 / p(a)]`` scenes' worth of evidence about the target:
the mean over scenes of the target's squared probabilities over the logging policy's, inverted. For a
deterministic target that is ``1 / E[1 / p(target's choice)]``; under epsilon-greedy exploration around
the engineered picker, ``p = (1 - epsilon) [the picker's choice] + epsilon / K``.

The decision is a two-sided (or one-sided) test that the target's rate ``mu1 = mu0 + change`` differs
from a reference rate ``mu0`` (the deployed picker's, say), made as the report makes it: the estimate's
interval (``z_alpha`` standard errors at the estimate, as a Wald or a bootstrap interval is) excludes
the reference. With ``V(mu)`` the estimator's variance per logged scene at a rate ``mu`` and, when the
reference is itself measured on ``reference_picks`` independent picks, ``V_ref = mu0 (1 - mu0) /
reference_picks``, the test rejects past the boundary ``b = mu0 + z_alpha sqrt(V(b) / n + V_ref)`` (a
fixed point: the standard error is the one at the estimate), and its power on ``n`` scenes is

    power(n) = Phi((mu1 - b) / sqrt(V(mu1) / n + V_ref))

(the far tail of a two-sided test ignored); `exploration_size` solves ``power(n) = power`` for ``n``.
At large ``n`` this is the textbook ``n = (z_alpha + z_beta)^2 V(mu1) / change^2``; for rare rates the
standard error moves with the estimate, and a fall of a rate is harder to see than a rise of the same
size. ``V(mu) = mu (1 - mu) / ess_per_scene`` for SNIPS (the Kish approximation) and ``mu /
ess_per_scene - mu^2`` for IPS (exact when the reward is independent of the weight among matching
scenes). The doubly robust estimators need fewer scenes when their reward model explains part of the
variance: the SNIPS figure is the conservative one. The normal approximation needs some events: with
fewer than about ten expected matching failures the stated power is optimistic.
Rare failure codes dominate the answer: ``V1 / change^2`` grows
as ``1 / mu`` for a relative change of a rate ``mu``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import TYPE_CHECKING, Literal

import numpy as np

from pickeval.metrics.errors import MetricError
from pickeval.metrics.off_policy import argmax_target
from pickeval.metrics.off_policy_inputs import check_candidates, check_offsets, check_target
from pickeval.metrics.power import _check_level, _z_alpha

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "SIZE_ESTIMATORS",
    "ExplorationSize",
    "epsilon_greedy_ess_per_scene",
    "epsilon_greedy_probabilities",
    "ess_per_scene",
    "exploration_power",
    "exploration_size",
]

SizeEstimator = Literal["snips", "ips"]
SIZE_ESTIMATORS: tuple[SizeEstimator, ...] = ("snips", "ips")
_NORMAL = NormalDist()
# Past this many logged scenes a change is reported as not seeable (math.inf scenes).
_MAX_SCENES = 1e15


@dataclass(frozen=True)
class ExplorationSize:
    """The logged scenes (and exploration picks among them) a test of ``change`` needs.

    ``scenes`` is ``math.inf`` where no number of scenes suffices (a reference measured on too few
    picks: its own noise hides the change); ``effective_sample_size`` is the ESS the estimate needs;
    ``exploration_picks`` the scenes times ``exploring_share`` (epsilon for epsilon-greedy: the picks
    the cell made by exploring; 1 for uniform or softmax logging).
    """

    reference_rate: float
    target_rate: float
    change: float
    sig_level: float
    power: float
    alternative: str
    estimator: SizeEstimator
    ess_per_scene: float
    exploring_share: float
    reference_picks: float
    effective_sample_size: float
    scenes: float
    exploration_picks: float


def _rate(name: str, value: float) -> float:
    if not 0.0 <= value <= 1.0:
        msg = f"{name} must be a rate in [0, 1], got {value}"
        raise MetricError(msg)
    return float(value)


def _checked_share(ess_ratio: float, exploring_share: float) -> tuple[float, float]:
    if not 0.0 < ess_ratio <= 1.0:
        msg = (
            f"ess_per_scene must lie in (0, 1], got {ess_ratio}; it is the log's effective sample size "
            "over its scenes (0: the log never chose what the target would)"
        )
        raise MetricError(msg)
    if not 0.0 < exploring_share <= 1.0:
        msg = (
            f"exploring_share must lie in (0, 1] (epsilon for epsilon-greedy, 1 otherwise), "
            f"got {exploring_share}"
        )
        raise MetricError(msg)
    return float(ess_ratio), float(exploring_share)


def _target_variance(rate: float, ess_ratio: float, estimator: str) -> float:
    """Variance of the estimator per logged scene at the target's ``rate``."""
    if estimator == "snips":
        return rate * (1.0 - rate) / ess_ratio
    if estimator == "ips":
        return max(rate / ess_ratio - rate * rate, 0.0)
    msg = f"estimator {estimator!r}: choose one of {', '.join(SIZE_ESTIMATORS)}"
    raise MetricError(msg)


def _rates(reference_rate: float, change: float) -> tuple[float, float]:
    mu0 = _rate("reference_rate", reference_rate)
    if not math.isfinite(change) or change == 0.0:
        msg = f"change must be a non-zero difference of rates (target minus reference), got {change}"
        raise MetricError(msg)
    mu1 = mu0 + change
    if not 0.0 <= mu1 <= 1.0:
        msg = f"reference_rate {mu0} + change {change} = {mu1} is no rate; give a change within [0, 1]"
        raise MetricError(msg)
    return mu0, mu1


def _reference_picks(value: float) -> float:
    if not value > 0.0:
        msg = f"reference_picks must be > 0 (math.inf: the reference rate is known), got {value}"
        raise MetricError(msg)
    return float(value)


class _WaldTest:
    """The interval test of one question: where it rejects, and its power, for ``scenes`` logged scenes."""

    def __init__(
        self, mu0: float, mu1: float, *, ess_ratio: float, estimator: str, z_alpha: float, n_ref: float
    ) -> None:
        self.mu0, self.mu1, self.z_alpha = mu0, mu1, z_alpha
        self.ratio, self.estimator = ess_ratio, estimator
        self.reference_variance = mu0 * (1.0 - mu0) / n_ref
        self.sign = 1.0 if mu1 > mu0 else -1.0
        _target_variance(mu1, ess_ratio, estimator)  # refuses an unknown estimator early

    def variance(self, rate: float, scenes: float) -> float:
        rate = min(max(rate, 0.0), 1.0)
        return _target_variance(rate, self.ratio, self.estimator) / scenes + self.reference_variance

    def boundary(self, scenes: float) -> float:
        """The estimate at which the interval (``z_alpha`` standard errors at the estimate, as a Wald
        or a bootstrap interval is) first excludes the reference, on the side of the change.

        ``g(b) = |b - mu0| - z_alpha se(b)`` is convex in ``b`` (the standard error is concave) and
        negative at ``mu0``: it has one root between ``mu0`` and the end of the rate range, found by
        bisection; ``None`` where even the end (a rate of 0 or 1) would not reject.
        """
        end = 1.0 if self.sign > 0 else 0.0

        def excess(b: float) -> float:
            return abs(b - self.mu0) - self.z_alpha * math.sqrt(self.variance(b, scenes))

        if excess(end) < 0.0:
            return math.nan
        near, far = self.mu0, end
        for _ in range(200):
            middle = (near + far) / 2.0
            near, far = (middle, far) if excess(middle) < 0.0 else (near, middle)
            if abs(far - near) <= 1e-15:
                break
        return far

    def power(self, scenes: float) -> float:
        spread = math.sqrt(self.variance(self.mu1, scenes))
        boundary = self.boundary(scenes)
        if math.isnan(boundary):
            return 0.0
        gap = self.sign * (self.mu1 - boundary)
        if spread <= 0.0:
            return 1.0 if gap > 0.0 else 0.0
        return _NORMAL.cdf(gap / spread)


def _question(
    reference_rate: float,
    change: float,
    *,
    ess_per_scene: float,
    exploring_share: float,
    sig_level: float,
    alternative: str,
    estimator: str,
    reference_picks: float,
) -> tuple[_WaldTest, float]:
    """The checked test of one question, and the exploring share."""
    mu0, mu1 = _rates(reference_rate, change)
    ratio, share = _checked_share(ess_per_scene, exploring_share)
    test = _WaldTest(
        mu0,
        mu1,
        ess_ratio=ratio,
        estimator=estimator,
        z_alpha=_z_alpha(sig_level, alternative),
        n_ref=_reference_picks(reference_picks),
    )
    return test, share


def exploration_size(
    reference_rate: float,
    change: float,
    *,
    ess_per_scene: float,
    sig_level: float = 0.05,
    power: float = 0.8,
    alternative: str = "two_sided",
    estimator: SizeEstimator = "snips",
    exploring_share: float = 1.0,
    reference_picks: float = math.inf,
) -> ExplorationSize:
    """Logged scenes needed to tell a target rate of ``reference_rate + change`` from ``reference_rate``.

    ``ess_per_scene`` is what one logged scene is worth for this target (`ess_per_scene`, or an
    evaluation's ``effective_sample_size / n_scenes``); ``reference_picks`` the picks the reference
    rate was measured on (``math.inf``: known). See the module's note for the test and the variance.
    """
    wanted = _check_level("power", power)
    test, share = _question(
        reference_rate,
        change,
        ess_per_scene=ess_per_scene,
        exploring_share=exploring_share,
        sig_level=sig_level,
        alternative=alternative,
        estimator=estimator,
        reference_picks=reference_picks,
    )
    # The power grows with the scenes: bracket the answer by doubling, then bisect (in log scenes).
    low, high = 1.0, 2.0
    if test.power(low) >= wanted:
        scenes = low
    else:
        while test.power(high) < wanted and high < _MAX_SCENES:
            low, high = high, high * 2.0
        if test.power(high) < wanted:
            scenes = math.inf
        else:
            while high / low > 1.0 + 1e-10:
                middle = math.sqrt(low * high)
                low, high = (middle, high) if test.power(middle) < wanted else (low, middle)
            scenes = high
    return ExplorationSize(
        reference_rate=test.mu0,
        target_rate=test.mu1,
        change=float(change),
        sig_level=float(sig_level),
        power=wanted,
        alternative=alternative,
        estimator=estimator,
        ess_per_scene=test.ratio,
        exploring_share=share,
        reference_picks=float(reference_picks),
        effective_sample_size=scenes * test.ratio,
        scenes=scenes,
        exploration_picks=scenes * share,
    )


def exploration_power(
    reference_rate: float,
    change: float,
    *,
    scenes: float,
    ess_per_scene: float,
    sig_level: float = 0.05,
    alternative: str = "two_sided",
    estimator: SizeEstimator = "snips",
    reference_picks: float = math.inf,
) -> float:
    """The power of a log of ``scenes`` logged scenes to tell the change (the far tail ignored)."""
    if not scenes > 0.0:
        msg = f"scenes must be > 0, got {scenes}"
        raise MetricError(msg)
    test, _ = _question(
        reference_rate,
        change,
        ess_per_scene=ess_per_scene,
        exploring_share=1.0,
        sig_level=sig_level,
        alternative=alternative,
        estimator=estimator,
        reference_picks=reference_picks,
    )
    return test.power(float(scenes))


def ess_per_scene(target_prob: ArrayLike, logging_prob: ArrayLike, scene_offsets: ArrayLike) -> float:
    """What one logged scene is worth for a target: ``1 / mean_s sum_a pi(a)^2 / p(a)``.

    Both arguments are per-candidate probabilities (each scene's summing to 1), cut into scenes by
    ``scene_offsets``; a candidate the target may choose needs a logging probability above 0.
    """
    offsets = check_offsets(scene_offsets)
    target = check_target(target_prob, offsets)
    logging = check_target(logging_prob, offsets)
    unsupported = (target > 0.0) & (logging <= 0.0)
    if unsupported.any():
        first = int(np.flatnonzero(unsupported)[0])
        scene = int(np.searchsorted(offsets, first, side="right")) - 1
        msg = (
            f"logging_prob gives candidate {first - int(offsets[scene])} of scene {scene} probability 0 "
            "where the target may choose it: no exploration size makes up for missing support"
        )
        raise MetricError(msg)
    with np.errstate(divide="ignore", invalid="ignore"):
        second_moment = np.where(target > 0.0, target * target / logging, 0.0)
    per_scene = np.add.reduceat(second_moment, offsets[:-1])
    return float(1.0 / per_scene.mean())


def epsilon_greedy_probabilities(
    scores: ArrayLike, scene_offsets: ArrayLike, *, epsilon: float
) -> NDArray[np.float64]:
    """The cell's epsilon-greedy logging probabilities: ``(1 - epsilon) [top score] + epsilon / K``.

    The top score is the first of tied ones, as the cell breaks ties; ``epsilon = 1`` is uniform.
    """
    if not 0.0 < epsilon <= 1.0:
        msg = f"epsilon must lie in (0, 1] (0 never explores: no support), got {epsilon}"
        raise MetricError(msg)
    offsets = check_offsets(scene_offsets)
    check_candidates(scores, offsets, "scores")
    sizes = np.diff(offsets)
    uniform = np.repeat(epsilon / sizes, sizes)
    return uniform + (1.0 - epsilon) * argmax_target(scores, offsets)


def epsilon_greedy_ess_per_scene(epsilon: float, *, candidates: float, agreement: float) -> float:
    """``ess_per_scene`` of a deterministic target under epsilon-greedy logging, in closed form.

    Every scene has ``candidates`` candidates; the target chooses the picker's (greedy) candidate in a
    share ``agreement`` of the scenes: ``1 / (a / (1 - e + e / K) + (1 - a) K / e)``.
    """
    if not 0.0 < epsilon <= 1.0:
        msg = f"epsilon must lie in (0, 1] (0 never explores: no support), got {epsilon}"
        raise MetricError(msg)
    if not candidates >= 1.0 or not math.isfinite(candidates):
        msg = f"candidates must be a number of candidates per scene >= 1, got {candidates}"
        raise MetricError(msg)
    a = _rate("agreement", agreement)
    greedy = 1.0 - epsilon + epsilon / candidates
    return 1.0 / (a / greedy + (1.0 - a) * candidates / epsilon)
