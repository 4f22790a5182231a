"""Validation of the logged bandit data every off-policy estimator takes: ragged candidate sets.

Candidates of all scenes lie in flat arrays, scene ``s`` owning ``scene_offsets[s]:scene_offsets[s + 1]``
(so ``scene_offsets`` has one entry more than there are scenes, starts at 0 and ends at the number of
candidates). Per scene: the index of the logged (executed) candidate within its scene, its propensity
under the logging policy, and the observed reward.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike, NDArray

# Target probabilities of a scene must sum to 1 within this (float32-stored probabilities sum to 1 +- 1e-6).
_SUM_TOLERANCE = 1e-5


@dataclass(frozen=True)
class LoggedBandit:
    """Checked arrays: ``logged`` is the flat index of each scene's logged candidate."""

    offsets: NDArray[np.int64]
    logged: NDArray[np.int64]
    propensity: NDArray[np.float64]
    reward: NDArray[np.float64]

    @property
    def n_scenes(self) -> int:
        return int(self.propensity.size)

    @property
    def n_candidates(self) -> int:
        return int(self.offsets[-1])


def _refuse_first(bad: NDArray[np.bool_], message: Callable[[int], str]) -> None:
    """Refuse with the message about the first scene flagged in ``bad``, if any."""
    if bad.any():
        raise MetricError(message(int(np.flatnonzero(bad)[0])))


def _one_dimensional(values: ArrayLike, name: str, what: str) -> NDArray[np.generic]:
    array = np.asarray(values)
    if array.ndim != 1:
        msg = f"{name} must be one-dimensional, got shape {array.shape}; pass one value per {what}"
        raise MetricError(msg)
    return array


def _per_scene_floats(values: ArrayLike, n_scenes: int, name: str) -> NDArray[np.float64]:
    array = _one_dimensional(values, name, "scene")
    if not np.issubdtype(array.dtype, np.number) and array.dtype != np.bool_:
        msg = f"{name} must hold numbers, got dtype {array.dtype}"
        raise MetricError(msg)
    if array.size != n_scenes:
        msg = f"{name} has {array.size} values but scene_offsets gives {n_scenes} scenes; pass one per scene"
        raise MetricError(msg)
    return array.astype(np.float64, copy=False)


def check_offsets(scene_offsets: ArrayLike) -> NDArray[np.int64]:
    offsets = _one_dimensional(scene_offsets, "scene_offsets", "scene boundary")
    if not np.issubdtype(offsets.dtype, np.integer):
        msg = f"scene_offsets must hold integers, got dtype {offsets.dtype}; pass candidate positions"
        raise MetricError(msg)
    offsets = offsets.astype(np.int64, copy=False)
    if offsets.size < 2 or offsets[0] != 0:
        msg = (
            "scene_offsets must start at 0 and hold one entry more than there are scenes (at least one scene)"
        )
        raise MetricError(msg)
    sizes = np.diff(offsets)
    _refuse_first(
        sizes < 1, lambda s: f"scene_offsets must increase strictly: scene {s} has {sizes[s]} candidates"
    )
    return offsets


def check_candidates(values: ArrayLike, offsets: NDArray[np.int64], name: str) -> NDArray[np.float64]:
    """Per-candidate finite floats whose count adds up to the last offset."""
    array = _one_dimensional(values, name, "candidate")
    if array.size != offsets[-1]:
        msg = (
            f"{name} has {array.size} values but scene_offsets ends at {int(offsets[-1])} candidates; "
            "pass one value per candidate of every scene, in scene order"
        )
        raise MetricError(msg)
    floats = array.astype(np.float64, copy=False)
    if not np.isfinite(floats).all():
        bad = "NaN" if np.isnan(floats).any() else "infinite values"
        msg = f"{name} contains {bad}; score every candidate before estimating"
        raise MetricError(msg)
    return floats


def check_target(target_prob: ArrayLike, offsets: NDArray[np.int64]) -> NDArray[np.float64]:
    """The target policy's probability of each candidate: in [0, 1], summing to 1 within each scene."""
    prob = check_candidates(target_prob, offsets, "target_prob")
    if prob.min() < 0.0 or prob.max() > 1.0:
        msg = (
            f"target_prob has values outside [0, 1] (min {prob.min()}, max {prob.max()}); pass probabilities"
        )
        raise MetricError(msg)
    sums = np.add.reduceat(prob, offsets[:-1])
    _refuse_first(
        np.abs(sums - 1.0) > _SUM_TOLERANCE,
        lambda s: (
            f"target_prob of scene {s} sums to {sums[s]:.6g}, not 1; a target policy chooses one "
            "candidate of each scene (a deterministic target puts 1 on its choice)"
        ),
    )
    return prob


def check_logged(
    offsets: NDArray[np.int64], logged_action: ArrayLike, propensity: ArrayLike, reward: ArrayLike
) -> LoggedBandit:
    n_scenes = offsets.size - 1
    action = _one_dimensional(logged_action, "logged_action", "scene")
    if not np.issubdtype(action.dtype, np.integer):
        msg = f"logged_action must hold integer candidate indices within each scene, got dtype {action.dtype}"
        raise MetricError(msg)
    if action.size != n_scenes:
        msg = (
            f"logged_action has {action.size} values but scene_offsets describes {n_scenes} scenes; "
            "pass one per scene"
        )
        raise MetricError(msg)
    action = action.astype(np.int64, copy=False)
    sizes = np.diff(offsets)
    _refuse_first(
        (action < 0) | (action >= sizes),
        lambda s: (
            f"logged_action of scene {s} is {action[s]} but the scene has {sizes[s]} candidates; "
            "pass the index within the scene"
        ),
    )
    p = _per_scene_floats(propensity, n_scenes, "propensity")
    _refuse_first(
        ~((p > 0.0) & (p <= 1.0)),  # NaN fails both comparisons
        lambda s: (
            f"propensity of scene {s} is {p[s]}, outside (0, 1]; every logged choice needs the "
            "probability the logging policy gave it (a choice of probability 0 cannot have been logged)"
        ),
    )
    if (p == 1.0).all():
        msg = (
            "no support: the logging policy chose deterministically (every propensity is 1); "
            "log an exploration policy (uniform, epsilon-greedy, softmax) to estimate another policy"
        )
        raise MetricError(msg)
    r = _per_scene_floats(reward, n_scenes, "reward")
    if not np.isfinite(r).all():
        bad_reward = "NaN" if np.isnan(r).any() else "infinite values"
        msg = f"reward contains {bad_reward}; drop the scenes without an outcome"
        raise MetricError(msg)
    return LoggedBandit(offsets=offsets, logged=offsets[:-1] + action, propensity=p, reward=r)
