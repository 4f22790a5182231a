"""`evaluate_policies`: each model as the picker, from a hand-built exploration log with known truth."""

from __future__ import annotations

import hashlib
import json
import math
from typing import TYPE_CHECKING

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError
from pickeval.evaluate.overlap import TrainTestOverlapError
from pickeval.evaluate.policy_eval import DM_CAVEAT, PolicyEvalOptions, evaluate_policies
from pickeval.evaluate.policy_inputs import RATES, PolicyEvaluationError
from pickeval.evaluate.policy_rows import read_policy_run, shown_value
from pickeval.lake import Lake
from pickeval.metrics import ESTIMATORS, argmax_target, exploration_size
from pickeval.schemas.outcomes import Outcome
from pickeval.splits import make_split, read_split
from tests.evaluate._bandit_lake import BanditLog, scorer, write_bandit_lake, write_scores

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
FAST = PolicyEvalOptions(n_replicates=200)
GOOD = scorer("good")


def _good_scores(log: BanditLog, seed: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(log.p_success + rng.normal(0.0, 0.05, log.p_success.size), 0.0, 1.0)


def _truth(log: BanditLog, scores: np.ndarray, outcome: Outcome) -> float:
    chosen = argmax_target(scores, log.offsets)
    return float(np.add.reduceat(chosen * log.p_outcome[:, outcome], log.offsets[:-1]).mean())


@pytest.fixture(scope="module")
def logged(tmp_path_factory: pytest.TempPathFactory) -> BanditLog:
    log = write_bandit_lake(tmp_path_factory.mktemp("bandit") / "lake", scenes=1500, epsilon=0.5)
    write_scores(log, GOOD, _good_scores(log))
    return log


def test_every_target_rate_and_estimator_is_a_row_beside_the_logged_rates(logged: BanditLog) -> None:
    run = evaluate_policies(logged.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    targets = {(r.model_id, r.rate, r.estimator) for r in run.rows if r.role == "target"}
    assert targets == {
        (m, rate, e) for m in ("picker", GOOD.info.model_id) for rate in RATES for e in ESTIMATORS
    }
    observed = {r.rate: r for r in run.rows if r.role == "logging"}
    assert set(observed) == set(RATES)
    codes = np.array([o.code_name for o in Outcome], dtype=object)[logged.outcome]
    for rate, row in observed.items():
        assert row.estimate == pytest.approx(float(np.mean(codes == rate)))
        assert row.n_groups == 1500 // 5  # totes of five scenes
    ids = sorted(Lake(logged.root).committed_sources())
    assert run.source_set == hashlib.sha256("\n".join(ids).encode()).hexdigest()[:16]
    assert run.logging_policies == ("epsilon-greedy",)


def test_the_summary_sizes_the_exploration_a_halving_of_each_code_needs(logged: BanditLog) -> None:
    run = evaluate_policies(logged.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    row = run.row(GOOD.info.model_id, "mispick", "snips")
    observed = run.row("logging", "mispick", "observed").estimate
    size = exploration_size(observed, -0.5 * observed, ess_per_scene=row.effective_sample_size / row.n_scenes)
    lines = run.lines()
    start = lines.index(next(line for line in lines if line.startswith("good as the picker")))
    sized = next(line for line in lines[start:] if "to see a 50% fall with 80% power" in line)
    assert f"mispick {math.ceil(size.scenes):,}" in sized


def test_ips_is_the_weighted_mean_of_the_logged_outcomes_by_hand(logged: BanditLog) -> None:
    """The wiring: which candidate was logged, its propensity and the reward reach the estimator."""
    run = evaluate_policies(logged.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    target = argmax_target(_good_scores(logged), logged.offsets)
    w = target[logged.offsets[:-1] + logged.logged] / logged.propensity
    for outcome in (Outcome.SUCCESS, Outcome.MISPICK):
        reward = (logged.outcome == outcome).astype(float)
        row = run.row(GOOD.info.model_id, outcome.code_name, "ips")
        assert row.estimate == pytest.approx(float(np.mean(w * reward)), rel=1e-12)
        assert row.matches == int(np.count_nonzero(w))
        assert row.effective_sample_size == pytest.approx(float(w.sum() ** 2 / (w * w).sum()))


def test_snips_and_dr_intervals_of_a_good_model_hold_its_one_step_truth(logged: BanditLog) -> None:
    run = evaluate_policies(logged.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    truth = _truth(logged, _good_scores(logged), Outcome.SUCCESS)
    for estimator in ("snips", "dr"):
        row = run.row(GOOD.info.model_id, "success", estimator)
        assert row.status == "ok"
        assert row.low <= truth <= row.high, (estimator, row, truth)
    picker = run.row("picker", "success", "snips")
    assert picker.low <= _truth(logged, logged.picker_score, Outcome.SUCCESS) <= picker.high


def test_the_picker_has_no_direct_method_without_a_reward_model_and_one_with_it(logged: BanditLog) -> None:
    plain = evaluate_policies(logged.root, [], options=FAST, store=False)
    for estimator in ("dm", "dr", "switch_dr", "dr_shrinkage"):
        row = plain.row("picker", "success", estimator)
        assert (row.status, row.reason) == (
            "not_estimated",
            "picker's score is no probability; pass --reward-model",
        )
        assert shown_value(row.estimate, row.low, row.high, row.status, row.reason).startswith(
            "not estimated"
        )
    assert plain.row("picker", "success", "ips").status == "ok"
    helped = evaluate_policies(logged.root, [], options=FAST, reward_model=GOOD, store=False)  # type: ignore[arg-type]
    dr = helped.row("picker", "success", "dr")
    assert dr.status == "ok" and dr.reward_model_id == GOOD.info.model_id
    # the direct method's interval holds the reward model fixed: a stated DM row says so wherever shown
    dm = helped.row("picker", "success", "dm")
    assert (dm.status, dm.reason) == ("ok", DM_CAVEAT) and dr.reason == ""
    shown = shown_value(dm.estimate, dm.low, dm.high, dm.status, dm.reason)
    assert shown.startswith(f"{dm.estimate:.4f} [") and shown.endswith(f"({DM_CAVEAT})")
    assert shown_value(dm.estimate, dm.low, dm.high, dm.status, dm.reason, why=False).endswith("]")


def test_the_one_step_truth_is_the_mean_of_the_chosen_candidates_probability(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=800, epsilon=0.5, truth=True)
    scores = _good_scores(log)
    write_scores(log, GOOD, scores)
    run = evaluate_policies(log.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    for outcome in (Outcome.SUCCESS, Outcome.MISPICK, Outcome.AMNESTY):
        for mid, chosen in ((GOOD.info.model_id, scores), ("picker", log.picker_score)):
            row = run.row(mid, outcome.code_name, "dr")
            assert row.truth == pytest.approx(_truth(log, chosen, outcome), rel=1e-6)  # stored as float32
    assert all(r.truth is None for r in run.rows if r.role == "logging")
    success = run.row(GOOD.info.model_id, "success", "snips")
    assert success.low <= success.truth <= success.high  # type: ignore[operator]
    assert f"truth {success.truth:.4f}" in "\n".join(run.lines())


def test_without_candidate_truth_no_row_claims_one(logged: BanditLog) -> None:
    run = evaluate_policies(logged.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    assert all(r.truth is None for r in run.rows)


def test_a_model_trained_on_a_split_is_estimated_on_its_test_scenes_only(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=300, epsilon=0.5)
    lake = Lake(log.root)
    make_split(lake, name="s")
    roles = read_split(lake, "s")
    train = frozenset(
        p
        for p, r in zip(roles["pick_id"].to_pylist(), roles["role"].to_pylist(), strict=True)
        if r == "train"
    )
    test = [
        p for p, r in zip(roles["pick_id"].to_pylist(), roles["role"].to_pylist(), strict=True) if r == "test"
    ]
    model = scorer("fitted", split="s", trained_on=train)
    write_scores(log, model, _good_scores(log))
    run = evaluate_policies(log.root, [model], options=FAST, store=False)  # type: ignore[list-item]
    assert (run.split, run.split_role, run.n_scenes) == ("s", "test", len(test))
    assert run.row(model.info.model_id, "success", "ips").n_scenes == len(test)
    assert "(s / test)" in run.lines()[0]


def test_a_model_that_learned_from_a_logged_pick_is_refused_unless_allowed(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=100, epsilon=0.5)
    picks = Lake(log.root).table("picks", columns=["pick_id"])["pick_id"].to_pylist()
    model = scorer("leaky", trained_on=frozenset(picks[:10]))
    write_scores(log, model, _good_scores(log))
    with pytest.raises(TrainTestOverlapError, match="leaky"):
        evaluate_policies(log.root, [model], options=FAST, store=False)  # type: ignore[list-item]
    allowed = evaluate_policies(log.root, [model], options=FAST, store=False, allow_overlap=True)  # type: ignore[list-item]
    assert any("optimistic" in note for note in allowed.notes)


def test_a_run_is_stored_once_and_read_back(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=300, epsilon=1.0)
    first = evaluate_policies(log.root, [], options=FAST)
    assert first.stored
    again = evaluate_policies(log.root, [], options=FAST)
    assert not again.stored and again.run_id == first.run_id
    rows = read_policy_run(Lake(log.root))
    assert rows.num_rows == len(first.rows)
    assert set(rows["run_id"].to_pylist()) == {first.run_id}
    assert set(rows["source_set"].to_pylist()) == {first.source_set}
    other = evaluate_policies(log.root, [], options=PolicyEvalOptions(n_replicates=200, seed=5))
    assert other.stored and other.run_id != first.run_id


def test_a_run_records_the_lake_version_it_read_and_as_of_it_reads_it_again(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=300, epsilon=1.0)
    read_at = Lake(log.root).version
    assert read_at is not None
    first = evaluate_policies(log.root, [], options=FAST)
    assert first.lake_version == read_at and Lake(log.root).version == read_at + 1  # its rows
    rows = read_policy_run(Lake(log.root), first.run_id)
    assert set(rows["lake_version"].to_pylist()) == {read_at}
    seeded = ["--replicates", "200", "--seed", "5", "--json"]
    again = runner.invoke(app, ["policy-eval", "--lake", str(log.root), "--as-of", str(read_at), *seeded])
    assert again.exit_code == 0, again.output
    made = json.loads(again.output)
    assert made["lake_version"] == read_at and made["run_id"] != first.run_id
    # Stored in the latest lake, recorded at the version it read; the old snapshot is as it was.
    stored = read_policy_run(Lake(log.root), made["run_id"])
    assert set(stored["lake_version"].to_pylist()) == {read_at}
    with pytest.raises(ConfigError, match="no policy evaluation yet"):
        read_policy_run(Lake(log.root, as_of=read_at))


def test_the_threshold_rule_estimates_the_picks_it_makes_on_the_scenes_it_picks_in(logged: BanditLog) -> None:
    options = PolicyEvalOptions(n_replicates=200, rule="threshold", threshold=0.85)
    run = evaluate_policies(logged.root, [GOOD], options=options, store=False)  # type: ignore[list-item]
    scores = _good_scores(logged)
    top = np.maximum.reduceat(scores, logged.offsets[:-1])
    picks_here = top >= 0.85
    row = run.row(GOOD.info.model_id, "success", "ips")
    assert row.accepted_share == pytest.approx(float(picks_here.mean()))
    assert row.n_scenes == int(picks_here.sum())
    target = argmax_target(scores, logged.offsets)
    w = (target[logged.offsets[:-1] + logged.logged] / logged.propensity)[picks_here]
    reward = (logged.outcome == Outcome.SUCCESS)[picks_here]
    assert row.estimate == pytest.approx(float(np.mean(w * reward)), rel=1e-12)
    assert any("what a skipped scene leads to has no logged support" in n for n in run.notes)


def test_a_scene_the_model_did_not_score_is_left_out_and_said(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=200, epsilon=0.5)
    write_scores(log, GOOD, _good_scores(log), skip=30)
    run = evaluate_policies(log.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    assert run.row(GOOD.info.model_id, "success", "snips").n_scenes == 170
    assert run.row("picker", "success", "snips").n_scenes == 200
    assert "good: 30 scenes without every candidate scored left out" in run.notes


def test_picks_without_propensity_and_a_second_pick_of_a_scene_are_left_out_and_said(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=120, epsilon=0.5, unlogged=20, repeated=7)
    run = evaluate_policies(log.root, [], options=FAST, store=False)
    assert run.n_scenes == 100
    assert "20 of 127 picks carry no propensity and are left out" in run.notes
    assert "7 later picks of a scene already picked from are left out" in run.notes
    row = run.row("picker", "success", "ips")
    target = argmax_target(log.picker_score, log.offsets)
    w = (target[log.offsets[:-1] + log.logged] / log.propensity)[20:]
    assert row.estimate == pytest.approx(float(np.mean(w * (log.outcome == Outcome.SUCCESS)[20:])), rel=1e-12)


def test_a_log_without_any_propensity_is_refused(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=30, epsilon=0.5, unlogged=30)
    with pytest.raises(PolicyEvaluationError, match="no pick carries a propensity"):
        evaluate_policies(log.root, [], options=FAST)


def test_no_interval_wider_than_the_logged_rate_or_its_complement_reads_ok(logged: BanditLog) -> None:
    run = evaluate_policies(logged.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    rate = {r.rate: r.estimate for r in run.rows if r.role == "logging"}
    judged = [r for r in run.rows if r.role == "target" and r.status != "not_estimated"]
    for r in judged:
        scale = min(rate[r.rate], 1.0 - rate[r.rate])
        if r.status == "ok":
            assert r.high - r.low <= scale, r
        elif "exceeds" in r.reason and "max_interval_width" not in r.reason:
            assert r.high - r.low > scale, r
    assert any("cannot tell a halving from a doubling" in r.reason for r in judged)


def test_a_small_log_says_too_few_to_tell_and_never_prints_the_number(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=60, epsilon=0.3)
    write_scores(log, GOOD, _good_scores(log))
    run = evaluate_policies(log.root, [GOOD], options=FAST, store=False)  # type: ignore[list-item]
    few = [r for r in run.rows if r.status == "too_few"]
    assert {r.rate for r in few} >= {"amnesty", "damage"}
    printed = "\n".join(run.lines(estimators=ESTIMATORS))
    for r in few:
        if math.isfinite(r.estimate) and r.role == "target":
            assert f"{r.estimate:.4f} [{r.low:.4f}" not in printed
    assert "too few to tell" in printed


def test_a_deterministic_log_is_refused_in_one_line(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=50, epsilon=0.0)
    with pytest.raises(
        PolicyEvaluationError, match="no support: the logging policy chose deterministically"
    ) as err:
        evaluate_policies(log.root, [], options=FAST)
    assert "\n" not in str(err.value) and "policy standard" in str(err.value)


def test_a_model_without_candidate_predictions_is_refused_naming_the_command(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=50, epsilon=0.5)
    with pytest.raises(PolicyEvaluationError, match="--model good --candidates` first"):
        evaluate_policies(log.root, [GOOD], options=FAST)  # type: ignore[list-item]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rule": "threshold"}, "--threshold goes with --rule threshold"),
        ({"threshold": 0.5}, "--threshold goes with --rule threshold"),
        ({"rule": "softmax"}, 'rule must be one of argmax, threshold, got "softmax"'),
        ({"estimators": ("ips", "magic")}, "--estimators ips,magic: choose from"),
    ],
)
def test_options_that_ask_nothing_are_refused(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("(", r"\(")):
        PolicyEvalOptions(**kwargs)  # type: ignore[arg-type]
