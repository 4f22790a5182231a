"""The exploration size: closed forms, its inverse, refusals, and the stated power against simulation."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from pickeval.metrics import (
    epsilon_greedy_ess_per_scene,
    epsilon_greedy_probabilities,
    ess_per_scene,
    exploration_power,
    exploration_size,
    off_policy_estimates,
)
from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from numpy.typing import NDArray

_Z80_TWO_SIDED = 1.959963984540054 + 0.8416212335729143


@dataclass(frozen=True)
class Scenes:
    """Ragged scenes, epsilon-greedy logging around candidate 0, a deterministic target."""

    offsets: NDArray[np.int64]
    logging: NDArray[np.float64]  # per candidate
    target: NDArray[np.float64]  # per candidate, one 1 per scene
    expected_ess_per_scene: float  # 1 / E[1 / p(target's choice)] over the scene distribution


def _scenes(rng: np.random.Generator, n: int, *, epsilon: float, agreement: float) -> Scenes:
    sizes = rng.integers(5, 21, n)
    offsets = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
    greedy = np.zeros(int(offsets[-1]))
    greedy[offsets[:-1]] = 1.0  # the picker's top score: candidate 0 of each scene
    logging = epsilon_greedy_probabilities(greedy, offsets, epsilon=epsilon)
    agrees = rng.random(n) < agreement
    other = 1 + (rng.random(n) * (sizes - 1)).astype(np.int64)
    target = np.zeros_like(logging)
    target[offsets[:-1] + np.where(agrees, 0, other)] = 1.0
    k = np.arange(5, 21, dtype=np.float64)
    inverse = agreement / (1.0 - epsilon + epsilon / k) + (1.0 - agreement) * k / epsilon
    return Scenes(offsets, logging, target, float(1.0 / inverse.mean()))


def test_ess_per_scene_of_a_deterministic_target_is_the_inverse_mean_inverse_propensity() -> None:
    rng = np.random.default_rng(1)
    s = _scenes(rng, 400, epsilon=0.3, agreement=0.2)
    chosen = s.logging[s.target == 1.0]
    assert ess_per_scene(s.target, s.logging, s.offsets) == pytest.approx(
        1.0 / np.mean(1.0 / chosen), rel=1e-12
    )


def test_the_closed_form_of_epsilon_greedy_is_the_mean_over_scenes_of_k_candidates() -> None:
    offsets = np.arange(0, 41, 8)  # five scenes of 8 candidates, the greedy one first
    greedy = np.zeros(40)
    greedy[offsets[:-1]] = 1.0
    logging = epsilon_greedy_probabilities(greedy, offsets, epsilon=0.2)
    target = np.zeros(40)
    target[[0, 8, 19, 30, 33]] = 1.0  # agrees with the picker in 2 of 5 scenes
    closed = epsilon_greedy_ess_per_scene(0.2, candidates=8, agreement=0.4)
    assert closed == pytest.approx(ess_per_scene(target, logging, offsets), rel=1e-12)
    assert epsilon_greedy_ess_per_scene(1.0, candidates=8, agreement=0.4) == pytest.approx(1 / 8)
    with pytest.raises(MetricError, match="candidates must be"):
        epsilon_greedy_ess_per_scene(0.2, candidates=0.5, agreement=0.4)
    with pytest.raises(MetricError, match="agreement must be a rate"):
        epsilon_greedy_ess_per_scene(0.2, candidates=8, agreement=1.5)


def test_ess_per_scene_of_uniform_logging_is_one_over_k_and_of_the_logging_policy_itself_one() -> None:
    offsets = np.array([0, 4, 8, 12])
    uniform = np.full(12, 0.25)
    target = np.zeros(12)
    target[[0, 5, 10]] = 1.0
    assert ess_per_scene(target, uniform, offsets) == pytest.approx(0.25)
    assert ess_per_scene(uniform, uniform, offsets) == pytest.approx(1.0)


def test_epsilon_greedy_probabilities_put_the_greedy_share_on_the_first_top_score() -> None:
    offsets = np.array([0, 3, 5])
    got = epsilon_greedy_probabilities([0.2, 0.9, 0.9, 0.5, 0.1], offsets, epsilon=0.3)
    np.testing.assert_allclose(got, [0.1, 0.8, 0.1, 0.85, 0.15])
    np.testing.assert_allclose(epsilon_greedy_probabilities([1.0, 0.0], [0, 2], epsilon=1.0), [0.5, 0.5])


def test_a_small_change_of_a_common_rate_needs_the_textbook_scenes() -> None:
    """Where the standard error hardly moves with the estimate: n = (z_a + z_b)^2 mu1 (1 - mu1) / d^2."""
    size = exploration_size(0.5, 0.002, ess_per_scene=0.05, exploring_share=0.1)
    ess = _Z80_TWO_SIDED**2 * 0.502 * 0.498 / 0.002**2
    assert size.effective_sample_size == pytest.approx(ess, rel=1e-3)
    assert size.scenes == pytest.approx(ess / 0.05, rel=1e-3)
    assert size.exploration_picks == pytest.approx(size.scenes * 0.1, rel=1e-12)
    assert size.target_rate == pytest.approx(0.502)


def test_exploration_power_is_the_inverse_of_exploration_size() -> None:
    variants: list[dict[str, Any]] = [
        {},
        {"estimator": "ips"},
        {"reference_picks": 5e5},
        {"alternative": "one_sided"},
    ]
    for kwargs in variants:
        for change in (-0.03, 0.03):
            got = exploration_size(0.1, change, ess_per_scene=0.2, power=0.9, **kwargs)
            power = exploration_power(0.1, change, scenes=got.scenes, ess_per_scene=0.2, **kwargs)
            assert power == pytest.approx(0.9, abs=1e-6), (kwargs, change)
            half = exploration_power(0.1, change, scenes=got.scenes / 2, ess_per_scene=0.2, **kwargs)
            assert half < 0.9


def test_a_fall_of_a_rare_rate_is_harder_to_see_than_a_rise_of_the_same_size() -> None:
    """The interval's standard error shrinks with the estimate: a rise crosses the boundary sooner."""
    rise = exploration_size(0.006, 0.003, ess_per_scene=0.05)
    fall = exploration_size(0.006, -0.003, ess_per_scene=0.05)
    assert fall.scenes < rise.scenes  # the falling rate's own variance is smaller ...
    textbook_fall = _Z80_TWO_SIDED**2 * 0.003 * 0.997 / 0.003**2 / 0.05
    assert fall.scenes > 1.1 * textbook_fall  # ... but its boundary lies further out than the textbook's


def test_a_rarer_rate_and_a_smaller_share_need_more_scenes() -> None:
    common = exploration_size(0.1, 0.05, ess_per_scene=0.05).scenes
    rare = exploration_size(0.01, 0.005, ess_per_scene=0.05).scenes
    assert rare > 5 * common
    assert exploration_size(0.1, 0.05, ess_per_scene=0.01).scenes == pytest.approx(5 * common)
    ips = exploration_size(0.1, 0.05, ess_per_scene=0.05, estimator="ips").scenes
    assert ips > common  # IPS pays the weights' variance on the failures too


def test_a_reference_measured_on_too_few_picks_makes_the_change_unseeable() -> None:
    size = exploration_size(0.1, 0.01, ess_per_scene=0.5, reference_picks=1000)
    assert math.isinf(size.scenes)
    assert math.isinf(size.exploration_picks)
    finite = exploration_size(0.1, 0.01, ess_per_scene=0.5, reference_picks=1e6)
    assert finite.scenes > exploration_size(0.1, 0.01, ess_per_scene=0.5).scenes


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"change": 0.0}, "change must be a non-zero difference"),
        ({"change": 0.95}, "is no rate"),
        ({"ess_per_scene": 0.0}, "ess_per_scene must lie in (0, 1]"),
        ({"ess_per_scene": 1.5}, "ess_per_scene must lie in (0, 1]"),
        ({"exploring_share": 0.0}, "exploring_share must lie in (0, 1]"),
        ({"power": 1.0}, "power must lie in (0, 1)"),
        ({"sig_level": math.nan}, "sig_level must lie in (0, 1)"),
        ({"alternative": "less"}, "alternative 'less'"),
        ({"estimator": "dm"}, "estimator 'dm'"),
        ({"reference_picks": 0.0}, "reference_picks must be > 0"),
        ({"reference_rate": -0.1}, "reference_rate must be a rate"),
    ],
)
def test_exploration_size_refuses_what_is_no_question(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"reference_rate": 0.1, "change": 0.05, "ess_per_scene": 0.1, **kwargs}
    with pytest.raises(MetricError, match=message.replace("(", r"\(").replace(")", r"\)")):
        exploration_size(**args)  # type: ignore[arg-type]


def test_ess_per_scene_refuses_a_target_choice_without_logging_support() -> None:
    with pytest.raises(MetricError, match="candidate 1 of scene 1 probability 0"):
        ess_per_scene([1.0, 0.0, 0.0, 1.0], [0.5, 0.5, 1.0, 0.0], [0, 2, 4])
    with pytest.raises(MetricError, match="epsilon must lie in"):
        epsilon_greedy_probabilities([1.0, 0.0], [0, 2], epsilon=0.0)


def _draw_logged(rng: np.random.Generator, s: Scenes) -> NDArray[np.int64]:
    """The flat index of each scene's logged candidate, drawn from the logging probabilities."""
    cumulative = np.cumsum(s.logging)
    before = cumulative[s.offsets[:-1]] - s.logging[s.offsets[:-1]]
    u = before + rng.random(s.offsets.size - 1) * (cumulative[s.offsets[1:] - 1] - before)
    return np.minimum(np.searchsorted(cumulative, u, side="right"), s.offsets[1:] - 1)


def _simulated_power(
    rng: np.random.Generator,
    *,
    scenes: int,
    n_logs: int,
    reference: float,
    target_rate: float,
    epsilon: float,
    agreement: float,
) -> float:
    """Share of simulated logs whose SNIPS 95 % Wald interval excludes the reference rate."""
    rejected = 0
    for _ in range(n_logs):
        s = _scenes(rng, scenes, epsilon=epsilon, agreement=agreement)
        flat = _draw_logged(rng, s)
        w = s.target[flat] / s.logging[flat]
        # Rewards of the target's choice have the target's rate; others never weigh in.
        reward = (rng.random(scenes) < np.where(w > 0, target_rate, 0.5)).astype(np.float64)
        estimate = float(np.sum(w * reward) / np.sum(w))
        se = math.sqrt(float(np.sum(w * w * (reward - estimate) ** 2))) / float(np.sum(w))
        rejected += int(abs(estimate - reference) > 1.959963984540054 * se)
    return rejected / n_logs


@pytest.mark.slow
@pytest.mark.parametrize(
    ("reference", "change", "epsilon", "agreement"),
    [(0.1, 0.05, 0.3, 0.3), (0.06, -0.03, 1.0, 0.0), (0.85, -0.07, 0.3, 0.5)],
)
def test_the_stated_scenes_give_the_stated_power_in_simulation(
    reference: float, change: float, epsilon: float, agreement: float
) -> None:
    """400 simulated logs of the stated size: the SNIPS test rejects in 80 % of them within 3 binomial SE."""
    rng = np.random.default_rng(7)
    expected = _scenes(rng, 10, epsilon=epsilon, agreement=agreement).expected_ess_per_scene
    size = exploration_size(reference, change, ess_per_scene=expected, exploring_share=epsilon)
    n_logs = 400
    power = _simulated_power(
        rng,
        scenes=math.ceil(size.scenes),
        n_logs=n_logs,
        reference=reference,
        target_rate=reference + change,
        epsilon=epsilon,
        agreement=agreement,
    )
    assert abs(power - 0.8) <= 3.0 * math.sqrt(0.8 * 0.2 / n_logs), (power, size.scenes)


@pytest.mark.slow
def test_the_bootstrap_interval_of_off_policy_estimates_has_the_stated_power() -> None:
    """The interval a report reads (tote bootstrap of SNIPS) rejects at the stated rate, 200 logs."""
    rng = np.random.default_rng(11)
    reference, change, epsilon, agreement = 0.2, 0.08, 0.5, 0.2
    expected = _scenes(rng, 10, epsilon=epsilon, agreement=agreement).expected_ess_per_scene
    n = math.ceil(exploration_size(reference, change, ess_per_scene=expected).scenes)
    n_logs, rejected = 200, 0
    for seed in range(n_logs):
        s = _scenes(rng, n, epsilon=epsilon, agreement=agreement)
        flat = _draw_logged(rng, s)
        logged = flat - s.offsets[:-1]
        reward = (rng.random(n) < np.where(s.target[flat] > 0, reference + change, 0.5)).astype(np.float64)
        result = off_policy_estimates(
            s.offsets, logged, s.logging[flat], reward, s.target, groups=np.arange(n), estimators=["snips"],
            n_replicates=200, seed=seed, max_interval_width=math.inf,
        )  # fmt: skip
        rejected += int(not result["snips"].low <= reference <= result["snips"].high)
    assert abs(rejected / n_logs - 0.8) <= 3.0 * math.sqrt(0.8 * 0.2 / n_logs), (rejected, n)
