"""The checks of logged bandit data (``pickeval.metrics.off_policy_inputs``), every refusal word for
word and every conversion by value, where mutation testing (``make mutation``) found the refusals
matched by their first words only: the rest of each message names the fix."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.metrics.errors import MetricError
from pickeval.metrics.off_policy import OffPolicyEvaluation, off_policy_estimates
from pickeval.metrics.off_policy_inputs import (
    LoggedBandit,
    check_candidates,
    check_logged,
    check_offsets,
    check_target,
)

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

OFFSETS = np.array([0, 2, 5])  # two scenes: two candidates, then three


def refusal(call: object, *args: object) -> str:
    assert callable(call)
    with pytest.raises(MetricError) as refused:
        call(*args)
    return str(refused.value)


def test_offsets_refusals_name_the_fix() -> None:
    assert refusal(check_offsets, [[0, 1]]) == (
        "scene_offsets must be one-dimensional, got shape (1, 2); pass one value per scene boundary"
    )
    assert refusal(check_offsets, [0.0, 1.0]) == (
        "scene_offsets must hold integers, got dtype float64; pass candidate positions"
    )
    for bad in ([0], [1, 2]):
        assert refusal(check_offsets, bad) == (
            "scene_offsets must start at 0 and hold one entry more than there are scenes (at least one scene)"
        )
    assert (
        refusal(check_offsets, [0, 2, 2, 4])
        == "scene_offsets must increase strictly: scene 1 has 0 candidates"
    )


def test_offsets_become_int64_without_touching_the_caller_s_array() -> None:
    given = np.array([0, 1, 3], dtype=np.int32)
    got = check_offsets(given)
    assert got.dtype == np.int64
    np.testing.assert_array_equal(got, [0, 1, 3])


def test_candidate_refusals_name_the_argument_and_the_fix() -> None:
    assert refusal(check_candidates, [[0.1]], OFFSETS, "q_hat") == (
        "q_hat must be one-dimensional, got shape (1, 1); pass one value per candidate"
    )
    assert refusal(check_candidates, [0.1, 0.2], OFFSETS, "q_hat") == (
        "q_hat has 2 values but scene_offsets ends at 5 candidates; "
        "pass one value per candidate of every scene, in scene order"
    )
    assert refusal(check_candidates, [0.1, np.inf, np.nan, 0, 0], OFFSETS, "q_hat") == (
        "q_hat contains NaN; score every candidate before estimating"
    )
    assert refusal(check_candidates, [0.1, np.inf, 0, 0, 0], OFFSETS, "q") == (
        "q contains infinite values; score every candidate before estimating"
    )
    got = check_candidates(np.array([1, 0, 1, 1, 0]), OFFSETS, "q")
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [1.0, 0.0, 1.0, 1.0, 0.0])


def test_target_refusals_name_the_scene_and_the_fix() -> None:
    assert refusal(check_target, [0.5, 0.5, 1.5, -0.5, 0.0], OFFSETS) == (
        "target_prob has values outside [0, 1] (min -0.5, max 1.5); pass probabilities"
    )
    assert refusal(check_target, [0.5, 0.5, 0.2, 0.2, 0.2], OFFSETS) == (
        "target_prob of scene 1 sums to 0.6, not 1; a target policy chooses one "
        "candidate of each scene (a deterministic target puts 1 on its choice)"
    )
    # float32-stored probabilities: a sum off by 1e-6 is accepted
    np.testing.assert_array_equal(check_target([0.5, 0.500001, 1.0, 0.0, 0.0], OFFSETS)[:2], [0.5, 0.500001])


def logged(
    action: ArrayLike = (1, 2), propensity: ArrayLike = (0.5, 0.25), reward: ArrayLike = (1.0, 0.0)
) -> LoggedBandit:
    return check_logged(check_offsets(OFFSETS), action, propensity, reward)


def test_logged_refusals_name_the_argument_the_scene_and_the_fix() -> None:
    assert refusal(logged, [[1, 2]]) == (
        "logged_action must be one-dimensional, got shape (1, 2); pass one value per scene"
    )
    assert refusal(logged, [1.0, 2.0]) == (
        "logged_action must hold integer candidate indices within each scene, got dtype float64"
    )
    assert refusal(logged, [1]) == (
        "logged_action has 1 values but scene_offsets describes 2 scenes; pass one per scene"
    )
    assert refusal(logged, [1, 3]) == (
        "logged_action of scene 1 is 3 but the scene has 3 candidates; pass the index within the scene"
    )
    assert refusal(logged, [-1, 0]) == (
        "logged_action of scene 0 is -1 but the scene has 2 candidates; pass the index within the scene"
    )
    assert refusal(logged, (1, 2), [[0.5, 0.5]]) == (
        "propensity must be one-dimensional, got shape (1, 2); pass one value per scene"
    )
    assert refusal(logged, (1, 2), ["a", "b"]) == "propensity must hold numbers, got dtype <U1"
    assert refusal(logged, (1, 2), [0.5]) == (
        "propensity has 1 values but scene_offsets gives 2 scenes; pass one per scene"
    )
    assert refusal(logged, (1, 2), [0.5, 0.0]) == (
        "propensity of scene 1 is 0.0, outside (0, 1]; every logged choice needs the "
        "probability the logging policy gave it (a choice of probability 0 cannot have been logged)"
    )
    assert refusal(logged, (1, 2), (0.5, 0.5), [[1.0, 0.0]]) == (
        "reward must be one-dimensional, got shape (1, 2); pass one value per scene"
    )
    assert refusal(logged, (1, 2), (0.5, 0.5), [1.0, np.nan]) == (
        "reward contains NaN; drop the scenes without an outcome"
    )


def test_logged_choices_become_flat_indices_and_floats() -> None:
    got = logged(np.array([1, 2], dtype=np.int16), [1, 0.25], [True, False])
    np.testing.assert_array_equal(got.logged, [1, 4])
    assert got.logged.dtype == np.int64
    np.testing.assert_array_equal(got.propensity, [1.0, 0.25])
    np.testing.assert_array_equal(got.reward, [1.0, 0.0])
    assert got.reward.dtype == np.float64
    assert (got.n_scenes, got.n_candidates) == (2, 5)


def _one_match(
    *,
    estimators: list[str],
    n_replicates: int = 20,
    min_matches: int = 10,
    max_interval_width: float = 0.2,
    min_effective_sample_size: float = 30.0,
) -> OffPolicyEvaluation:
    """Two scenes of two candidates; the target can agree with the log in scene 0 only, where the
    propensity is 0.5 and the target's probability 0.4: w = 0.8, so sum w^2 is below 1."""
    return off_policy_estimates(
        [0, 2, 4],
        [0, 1],
        [0.5, 0.5],
        [1.0, 0.0],
        [0.4, 0.6, 1.0, 0.0],
        groups=["a", "b"],
        estimators=estimators,
        n_replicates=n_replicates,
        seed=3,
        min_matches=min_matches,
        max_interval_width=max_interval_width,
        min_effective_sample_size=min_effective_sample_size,
    )


def test_the_effective_sample_size_of_weights_below_one_is_kish_s() -> None:
    """ESS = (sum w)^2 / sum w^2, also when sum w^2 is below 1: one scene of weight 0.8 is one scene."""
    got = _one_match(estimators=["ips"])["ips"]
    assert got.effective_sample_size == pytest.approx(1.0, abs=1e-12)
    assert got.matches == 1
    assert got.estimate == pytest.approx(0.8 * 1.0 / 2, abs=1e-12)  # IPS: sum of w r over the scenes


def test_two_replicates_are_enough_for_an_interval() -> None:
    """IPS divides by the scenes drawn, never zero: both replicates have a value."""
    got = _one_match(
        estimators=["ips"],
        n_replicates=2,
        min_matches=0,
        min_effective_sample_size=0.0,
        max_interval_width=math.inf,
    )["ips"]
    assert np.isfinite(got.replicates).all()
    assert got.replicates.size == 2
    assert (got.low, got.high) == pytest.approx(tuple(np.quantile(got.replicates, [0.025, 0.975])), abs=1e-15)
    assert (got.status, got.reason) == ("ok", "")


def test_a_negative_match_count_is_refused_word_for_word() -> None:
    message = refusal(lambda: _one_match(estimators=["ips"], min_matches=-1))
    assert message == "min_matches must be >= 0, got -1"
