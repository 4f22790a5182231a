from __future__ import annotations

import importlib.util
import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.metrics import ESTIMATORS, argmax_target, off_policy_estimates, scene_resample_counts
from pickeval.metrics.errors import MetricError
from tests.support.shared import in_ci

if TYPE_CHECKING:
    from numpy.typing import NDArray


@dataclass(frozen=True)
class Bandit:
    """A logged contextual bandit on ragged candidate sets, with the truth of each candidate."""

    offsets: NDArray[np.int64]
    logged: NDArray[np.int64]  # index within the scene
    propensity: NDArray[np.float64]
    reward: NDArray[np.float64]
    target: NDArray[np.float64]
    model: NDArray[np.float64]
    groups: NDArray[np.int64]
    truth: float  # the target's expected reward on these scenes (one-step truth)


def _bandit(seed: int, n_scenes: int = 600, *, epsilon: float = 0.5) -> Bandit:
    """Scenes of 2-6 candidates, epsilon-greedy logging around a noisy score, an argmax target."""
    rng = np.random.default_rng(seed)
    sizes = rng.integers(2, 7, n_scenes)
    offsets = np.concatenate(([0], np.cumsum(sizes))).astype(np.int64)
    scene = np.repeat(np.arange(n_scenes), sizes)
    tote = rng.normal(0.0, 0.8, n_scenes // 10 + 1)[np.arange(n_scenes) // 10]  # shared by a tote
    logit = rng.normal(0.5, 1.0, offsets[-1]) + tote[scene]
    p_success = 1.0 / (1.0 + np.exp(-logit))
    logging_score = argmax_target(logit + rng.normal(0.0, 1.5, logit.size), offsets)
    logging = (1.0 - epsilon) * logging_score + epsilon / sizes[scene]
    logged = np.array([rng.choice(k, p=logging[o : o + k]) for o, k in zip(offsets[:-1], sizes, strict=True)])
    flat = offsets[:-1] + logged
    reward = (rng.random(n_scenes) < p_success[flat]).astype(np.float64)
    target = argmax_target(logit + rng.normal(0.0, 0.7, logit.size), offsets)
    model = np.clip(p_success + rng.normal(0.0, 0.1, logit.size), 0.0, 1.0)
    truth = float(np.add.reduceat(target * p_success, offsets[:-1]).mean())
    return Bandit(offsets, logged, logging[flat], reward, target, model, np.arange(n_scenes) // 10, truth)


def _estimate(b: Bandit, **options: object) -> dict[str, float]:
    result = off_policy_estimates(
        b.offsets,
        b.logged,
        b.propensity,
        b.reward,
        b.target,
        groups=b.groups,
        reward_model=b.model,
        n_replicates=int(options.pop("n_replicates", 20)),  # type: ignore[call-overload]
        **options,  # type: ignore[arg-type]
    )
    return {e.estimator: e.estimate for e in result.estimates}


def _naive(b: Bandit, tau: float, lam: float) -> dict[str, float]:
    """Every estimator by a loop over scenes, from the textbook formulas."""
    sums = dict.fromkeys(("n", "w", "ips", "dm", "dr", "switch_dr", "dr_shrinkage"), 0.0)
    for s in range(b.propensity.size):
        lo, hi = b.offsets[s], b.offsets[s + 1]
        pi, q = b.target[lo:hi], b.model[lo:hi]
        a = b.logged[s]
        w = pi[a] / b.propensity[s]
        dm = float(np.sum(pi * q))
        residual = b.reward[s] - q[a]
        sums["n"] += 1
        sums["w"] += w
        sums["ips"] += w * b.reward[s]
        sums["dm"] += dm
        sums["dr"] += dm + w * residual
        sums["switch_dr"] += dm + (w if w <= tau else 0.0) * residual
        sums["dr_shrinkage"] += dm + lam * w / (w * w + lam) * residual
    out = {k: sums[k] / sums["n"] for k in ("ips", "dm", "dr", "switch_dr", "dr_shrinkage")}
    out["snips"] = sums["ips"] / sums["w"]
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_every_estimator_matches_a_loop_over_scenes(seed: int) -> None:
    b = _bandit(seed)
    got = _estimate(b, switch_tau=3.0, shrinkage_lambda=4.0)
    expected = _naive(b, 3.0, 4.0)
    assert set(got) == set(ESTIMATORS)
    for name in ESTIMATORS:
        assert got[name] == pytest.approx(expected[name], abs=1e-12), name
    assert got["switch_dr"] not in (pytest.approx(got["dr"]), pytest.approx(got["dm"]))


def test_replicates_are_the_estimator_on_the_drawn_totes() -> None:
    b = _bandit(3, n_scenes=200)
    result = off_policy_estimates(
        b.offsets, b.logged, b.propensity, b.reward, b.target, groups=b.groups, reward_model=b.model,
        n_replicates=30, seed=7,
    )  # fmt: skip
    counts = scene_resample_counts(int(b.groups.max()) + 1, n_replicates=30, seed=7)
    w = b.target[b.offsets[:-1] + b.logged] / b.propensity
    for r in (0, 11, 29):
        times = counts[r][b.groups]  # how often each scene enters replicate r: its tote's count
        ips = np.sum(times * w * b.reward) / np.sum(times)
        snips = np.sum(times * w * b.reward) / np.sum(times * w)
        assert result["ips"].replicates[r] == pytest.approx(ips, abs=1e-12)
        assert result["snips"].replicates[r] == pytest.approx(snips, abs=1e-12)
    ips_result = result["ips"]
    assert ips_result.low == pytest.approx(np.quantile(ips_result.replicates, 0.025))
    assert ips_result.high == pytest.approx(np.quantile(ips_result.replicates, 0.975))
    assert result.n_groups == 20


# A 3-action bandit in one context and a 2-action one in another: every logged outcome enumerated.
_MU = (np.array([0.5, 0.3, 0.2]), np.array([0.6, 0.4]))  # logging policy
_PI = (np.array([0.2, 0.5, 0.3]), np.array([1.0, 0.0]))  # target: stochastic, then deterministic
_P = (np.array([0.9, 0.4, 0.7]), np.array([0.25, 0.8]))  # success probability of each action
_Q = (np.array([0.6, 0.6, 0.1]), np.array([0.5, 0.3]))  # a wrong reward model


@pytest.mark.parametrize("name", ["ips", "dr"])
def test_ips_and_dr_are_exactly_unbiased_over_every_logged_outcome(name: str) -> None:
    """Two scenes (3 and 2 candidates): the expectation over all 6 x 4 logged outcomes is the truth."""
    truth = np.mean([np.dot(pi, p) for pi, p in zip(_PI, _P, strict=True)])
    offsets = np.array([0, 3, 5])
    outcomes = [
        [(a, r, mu[a] * (p[a] if r else 1.0 - p[a])) for a in range(mu.size) for r in (0, 1)]
        for mu, p in zip(_MU, _P, strict=True)
    ]
    expectation = 0.0
    for (a0, r0, p0), (a1, r1, p1) in itertools.product(*outcomes):
        result = off_policy_estimates(
            offsets, [a0, a1], [_MU[0][a0], _MU[1][a1]], [r0, r1], np.concatenate(_PI),
            groups=[0, 1], reward_model=np.concatenate(_Q), estimators=[name], n_replicates=2,
        )  # fmt: skip
        expectation += p0 * p1 * result[name].estimate
    assert expectation == pytest.approx(truth, abs=1e-12)
    assert truth == pytest.approx(0.5 * (0.18 + 0.2 + 0.21 + 0.25))


def test_ips_is_unbiased_by_monte_carlo_within_its_known_variance() -> None:
    mu, pi, p = _MU[0], _PI[0], _P[0]
    truth = float(np.dot(pi, p))
    variance = float(np.sum(pi**2 / mu * p)) - truth**2  # E[(w r)^2] - V^2 for one scene
    n = 200_000
    rng = np.random.default_rng(2024)
    logged = rng.choice(3, size=n, p=mu)
    reward = (rng.random(n) < p[logged]).astype(np.float64)
    result = off_policy_estimates(
        np.arange(n + 1) * 3, logged, mu[logged], reward, np.tile(pi, n), groups=np.arange(n),
        estimators=["ips"], n_replicates=2,
    )  # fmt: skip
    assert abs(result["ips"].estimate - truth) < 4.0 * math.sqrt(variance / n)


def test_snips_equals_ips_when_the_weights_average_one() -> None:
    # Uniform logging over 2 candidates, a deterministic target matching the log in half the scenes:
    # weights 2 and 0, mean 1.
    n = 40
    rng = np.random.default_rng(5)
    logged = np.tile([0, 1], n // 2)
    target = np.tile([1.0, 0.0], n)
    reward = rng.integers(0, 2, n).astype(np.float64)
    result = off_policy_estimates(
        np.arange(n + 1) * 2, logged, np.full(n, 0.5), reward, target, groups=np.arange(n) // 4,
        estimators=["ips", "snips"], n_replicates=5,
    )  # fmt: skip
    assert result["snips"].estimate == pytest.approx(result["ips"].estimate, abs=1e-15)
    assert result["ips"].estimate == pytest.approx(np.mean(2.0 * reward * (logged == 0)))
    assert result["ips"].matches == n // 2
    assert result["ips"].effective_sample_size == pytest.approx(n / 2)  # (sum w)^2 / sum w^2 = 40^2 / 80


def test_dr_equals_dm_when_the_reward_model_is_exact() -> None:
    b = _bandit(4)
    model = b.model.copy()
    model[b.offsets[:-1] + b.logged] = b.reward  # exact where a reward was observed
    result = off_policy_estimates(
        b.offsets, b.logged, b.propensity, b.reward, b.target, groups=b.groups, reward_model=model,
        estimators=["dm", "dr"], n_replicates=50, seed=1,
    )  # fmt: skip
    assert result["dr"].estimate == pytest.approx(result["dm"].estimate, abs=1e-12)
    np.testing.assert_allclose(result["dr"].replicates, result["dm"].replicates, atol=1e-12)
    assert result["dm"].estimate != pytest.approx(_estimate(b)["dm"])  # the model changed


def test_switch_and_shrinkage_run_from_dm_to_dr() -> None:
    b = _bandit(5)
    full = _estimate(b)
    at_zero = _estimate(b, switch_tau=0.0, shrinkage_lambda=0.0)
    assert full["switch_dr"] == full["dr"] == full["dr_shrinkage"]
    assert at_zero["switch_dr"] == pytest.approx(full["dm"], abs=1e-15)
    assert at_zero["dr_shrinkage"] == pytest.approx(full["dm"], abs=1e-15)
    assert full["dr"] != pytest.approx(full["dm"])
    # A weight equal to tau keeps its correction: uniform logging over 2, weights 0 and 2.
    n = 40
    args = (np.arange(n + 1) * 2, np.tile([0, 1], n // 2), np.full(n, 0.5), np.tile([1.0, 0.0], n // 2))
    options = {"groups": np.arange(n), "reward_model": np.full(2 * n, 0.3), "n_replicates": 2}
    dr = off_policy_estimates(*args, np.tile([1.0, 0.0], n), **options)  # type: ignore[arg-type]
    at_tau = off_policy_estimates(*args, np.tile([1.0, 0.0], n), switch_tau=2.0, **options)  # type: ignore[arg-type]
    assert at_tau["switch_dr"].estimate == dr["dr"].estimate != dr["dm"].estimate


def test_too_few_matches_and_wide_intervals_are_stated() -> None:
    b = _bandit(6, n_scenes=300)
    common = {"groups": b.groups, "reward_model": b.model, "n_replicates": 200, "seed": 3}
    args = (b.offsets, b.logged, b.propensity, b.reward, b.target)
    ok = off_policy_estimates(*args, max_interval_width=0.5, **common)  # type: ignore[arg-type]
    assert ok["dr"].status == "ok" and ok["dr"].reason == ""
    few = off_policy_estimates(*args, min_matches=ok["dr"].matches + 1, max_interval_width=0.5, **common)  # type: ignore[arg-type]
    assert {e.status for e in few.estimates} == {"too_few"}
    assert (
        few["dr"].reason
        == f"{ok['dr'].matches} matching scenes, fewer than min_matches={ok['dr'].matches + 1}"
    )
    width = ok["ips"].high - ok["ips"].low
    wide = off_policy_estimates(*args, max_interval_width=width * 0.99, **common)  # type: ignore[arg-type]
    assert wide["ips"].status == "too_few"
    assert wide["ips"].reason == f"interval width {width:.3g} exceeds max_interval_width={width * 0.99}"
    assert wide["ips"].estimate == ok["ips"].estimate  # the numbers are kept for diagnosis


def test_many_matches_whose_weights_hold_little_evidence_are_too_few() -> None:
    # 100 matched scenes logged at 1/2 (weight 2) and one at 1/1000 (weight 1000): 101 matches, but
    # the weights hold (200 + 1000)^2 / (100 * 4 + 1000^2) = 1.44 scenes' worth of evidence.
    n = 200
    logged = np.zeros(n, dtype=np.int64)
    propensity = np.full(n, 0.5)
    propensity[0] = 0.001
    target = np.tile([1.0, 0.0], n)
    target[2 * 101 :] = np.tile([0.0, 1.0], n - 101)  # the target agrees with the log on 101 scenes
    args = (np.arange(n + 1) * 2, logged, propensity, np.ones(n), target)
    common = {"groups": np.arange(n), "n_replicates": 50, "seed": 1, "estimators": ["ips", "snips"]}
    thin = off_policy_estimates(*args, max_interval_width=math.inf, **common)  # type: ignore[arg-type]
    ess = 1200.0**2 / (100 * 4 + 1000.0**2)
    assert thin["snips"].matches == 101 and thin["snips"].effective_sample_size == pytest.approx(ess)
    assert {e.status for e in thin.estimates} == {"too_few"}
    assert thin["snips"].reason == (
        f"effective sample size {ess:.3g} of 101 matching scenes, fewer than min_effective_sample_size=30"
    )
    assert thin.min_effective_sample_size == 30.0
    told = off_policy_estimates(*args, max_interval_width=math.inf, min_effective_sample_size=1.0, **common)  # type: ignore[arg-type]
    assert told["snips"].status == "ok" and told["snips"].estimate == thin["snips"].estimate
    # equal weights: the effective sample size is the matches count, and 101 >= 30 is stated
    even = off_policy_estimates(*args[:2], np.full(n, 0.5), *args[3:], max_interval_width=math.inf, **common)  # type: ignore[arg-type]
    assert even["snips"].effective_sample_size == pytest.approx(101) and even["snips"].status == "ok"
    with pytest.raises(MetricError, match="min_effective_sample_size must be >= 0, got -1"):
        off_policy_estimates(*args, min_effective_sample_size=-1.0, **common)  # type: ignore[arg-type]


def test_a_target_the_log_never_chose_has_no_snips_estimate() -> None:
    n = 30
    result = off_policy_estimates(
        np.arange(n + 1) * 2, np.zeros(n, dtype=np.int64), np.full(n, 0.5), np.ones(n),
        np.tile([0.0, 1.0], n), groups=np.arange(n), estimators=["ips", "snips"], n_replicates=10,
        min_matches=0, min_effective_sample_size=0.0,
    )  # fmt: skip
    assert result["ips"].estimate == 0.0 and result["ips"].effective_sample_size == 0.0
    assert math.isnan(result["snips"].estimate) and result["snips"].status == "too_few"
    assert result["snips"].reason == "only 0 of 10 replicates gave a value"


def test_argmax_target_puts_one_on_the_first_top_candidate() -> None:
    prob = argmax_target([0.1, 0.9, 0.9, 0.5, 0.2, 0.7], [0, 3, 4, 6])
    np.testing.assert_array_equal(prob, [0, 1, 0, 1, 0, 1])


def _refusal(**changes: object) -> str:
    arrays: dict[str, object] = {
        "scene_offsets": [0, 2, 5],
        "logged_action": [1, 0],
        "propensity": [0.5, 0.4],
        "reward": [1.0, 0.0],
        "target_prob": [0.0, 1.0, 1.0, 0.0, 0.0],
        "groups": [0, 1],
        "reward_model": [0.2, 0.3, 0.4, 0.5, 0.6],
    }
    arrays.update(changes)
    positional = [
        arrays.pop(k) for k in ("scene_offsets", "logged_action", "propensity", "reward", "target_prob")
    ]
    with pytest.raises(MetricError) as caught:
        off_policy_estimates(*positional, n_replicates=2, **arrays)  # type: ignore[arg-type]
    message = str(caught.value)
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"propensity": [0.0, 0.4]}, "propensity of scene 0 is 0.0, outside (0, 1]"),
        ({"propensity": [0.5, 1.2]}, "propensity of scene 1 is 1.2, outside (0, 1]"),
        ({"propensity": [0.5, math.nan]}, "propensity of scene 1 is nan, outside (0, 1]"),
        ({"propensity": [1.0, 1.0]}, "no support: the logging policy chose deterministically"),
        ({"reward": [1.0, math.nan]}, "reward contains NaN; drop the scenes without an outcome"),
        ({"reward": [1.0, math.inf]}, "reward contains infinite values; drop the scenes without an outcome"),
        ({"propensity": ["a", "b"]}, "propensity must hold numbers, got dtype <U1"),
        (
            {"logged_action": [0.5, 1.0]},
            "logged_action must hold integer candidate indices within each scene",
        ),
        ({"scene_offsets": [0, 2, 6]}, "target_prob has 5 values but scene_offsets ends at 6 candidates"),
        ({"scene_offsets": [1, 2, 5]}, "scene_offsets must start at 0"),
        ({"scene_offsets": [0, 2, 2, 5]}, "scene_offsets must increase strictly: scene 1 has 0 candidates"),
        ({"logged_action": [2, 0]}, "logged_action of scene 0 is 2 but the scene has 2 candidates"),
        ({"logged_action": [1]}, "logged_action has 1 values but scene_offsets describes 2 scenes"),
        ({"reward": [1.0, 0.0, 1.0]}, "reward has 3 values but scene_offsets gives 2 scenes"),
        ({"target_prob": [0.5, 1.0, 1.0, 0.0, 0.0]}, "target_prob of scene 0 sums to 1.5, not 1"),
        (
            {"target_prob": [0.0, 1.0, -0.1, 0.6, 0.5]},
            "target_prob has values outside [0, 1] (min -0.1, max 1.0)",
        ),
        (
            {"target_prob": [0.0, 1.0, 1.5, 0.0, 0.0]},
            "target_prob has values outside [0, 1] (min 0.0, max 1.5)",
        ),
        ({"reward_model": [0.2, 0.3, 0.4, 0.5, -math.inf]}, "reward_model contains infinite values"),
        ({"estimators": []}, "estimators is empty; choose from ['ips', 'snips', 'dm', 'dr', 'switch_dr'"),
        ({"reward_model": [0.2, math.nan, 0.4, 0.5, 0.6]}, "reward_model contains NaN"),
        ({"reward_model": None}, "reward_model is missing but ['dm', 'dr', 'dr_shrinkage', 'switch_dr']"),
        ({"groups": [0, 1, 2]}, "groups has shape (3,) for 2 scenes; pass one tote id per scene"),
        ({"estimators": ["ips", "magic"]}, "estimators holds 'magic'; choose from"),
        ({"switch_tau": -1.0}, "switch_tau must be >= 0"),
        (
            {"shrinkage_lambda": math.nan},
            "shrinkage_lambda must be >= 0 (math.inf keeps every correction), got nan",
        ),
        ({"max_interval_width": 0.0}, "max_interval_width must be > 0"),
    ],
)
def test_refusals_name_the_field_and_the_fix(changes: dict[str, object], expected: str) -> None:
    assert expected in _refusal(**changes)


def test_a_deterministic_log_is_refused_in_one_line() -> None:
    assert _refusal(propensity=[1.0, 1.0]) == (
        "no support: the logging policy chose deterministically (every propensity is 1); "
        "log an exploration policy (uniform, epsilon-greedy, softmax) to estimate another policy"
    )


def test_argmax_target_refuses_unscored_candidates() -> None:
    with pytest.raises(MetricError, match=r"^scores contains NaN; score every candidate before estimating$"):
        argmax_target([0.1, math.nan], [0, 2])


def test_the_defaults_are_stated_in_the_result() -> None:
    b = _bandit(9, n_scenes=100)
    result = off_policy_estimates(
        b.offsets, b.logged, b.propensity, b.reward, b.target, groups=b.groups, reward_model=b.model
    )
    assert (result.n_replicates, result.min_matches, result.max_interval_width) == (1000, 10, 0.2)
    assert result.switch_tau == result.shrinkage_lambda == math.inf
    assert result["dr"].replicates.size == 1000
    assert (result.n_scenes, result.n_groups, result.confidence) == (100, 10, 0.95)


def test_small_weights_of_a_stochastic_target_count_as_matches() -> None:
    # Target probability 0.3 on every logged candidate, propensity 0.5: every weight is 0.6.
    n = 20
    result = off_policy_estimates(
        np.arange(n + 1) * 2, np.zeros(n, dtype=np.int64), np.full(n, 0.5), np.ones(n),
        np.tile([0.3, 0.7], n), groups=np.arange(n), estimators=["ips"], n_replicates=2,
    )  # fmt: skip
    assert result["ips"].matches == n
    assert result["ips"].effective_sample_size == pytest.approx(n)
    assert result["ips"].estimate == pytest.approx(0.6)


def test_ips_and_snips_need_no_reward_model() -> None:
    b = _bandit(7, n_scenes=100)
    result = off_policy_estimates(
        b.offsets, b.logged, b.propensity, b.reward, b.target, groups=b.groups, estimators=["ips", "snips"],
        n_replicates=10,
    )  # fmt: skip
    assert [e.estimator for e in result.estimates] == ["ips", "snips"]
    with pytest.raises(MetricError, match="no estimator 'dr' in this evaluation"):
        result["dr"]


def test_ips_and_snips_agree_with_vw_estimators() -> None:
    if importlib.util.find_spec("estimators") is None and not in_ci():
        pytest.skip("vw-estimators is not installed: pip install -e '.[dev]'")
    from estimators.bandits import ips, snips  # type: ignore[import-untyped]

    b = _bandit(8)
    got = _estimate(b)
    vw_ips, vw_snips = ips.Estimator(), snips.Estimator()
    for s in range(b.propensity.size):
        p_pred = float(b.target[b.offsets[s] + b.logged[s]])
        for estimator in (vw_ips, vw_snips):
            estimator.add_example(p_log=float(b.propensity[s]), r=float(b.reward[s]), p_pred=p_pred)
    assert got["ips"] == pytest.approx(vw_ips.get(), abs=1e-12)
    assert got["snips"] == pytest.approx(vw_snips.get(), abs=1e-12)


@pytest.mark.slow
def test_snips_and_dr_intervals_cover_the_truth_at_their_nominal_rate() -> None:
    """Over 60 simulated logs, the 90 % intervals cover the one-step truth within binomial error."""
    n_seeds, nominal = 60, 0.9
    covered = dict.fromkeys(("snips", "dr"), 0)
    for seed in range(n_seeds):
        b = _bandit(100 + seed, n_scenes=800)
        result = off_policy_estimates(
            b.offsets, b.logged, b.propensity, b.reward, b.target, groups=b.groups, reward_model=b.model,
            estimators=["snips", "dr"], n_replicates=300, seed=seed, confidence=nominal,
        )  # fmt: skip
        for name in covered:
            covered[name] += int(result[name].low <= b.truth <= result[name].high)
    slack = 3.0 * math.sqrt(nominal * (1.0 - nominal) / n_seeds)
    for name, hits in covered.items():
        assert abs(hits / n_seeds - nominal) <= slack, (name, hits)
