"""Exploration policies of the cell log the propensity of their choice: each policy's log, ingested, holds
the propensity that its formula gives from the scene's logged scores (recomputed here), a seed
reproduces a log, and the draws follow the stated probabilities."""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.config import loads_config
from pickeval.errors import EXIT_USAGE, ConfigError
from pickeval.ingest import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.sim.cell import PickCell
from pickeval.sim.config import CellConfig
from pickeval.sim.logwriter import write_cell_log
from pickeval.sim.picker import Candidate, choose

if TYPE_CHECKING:
    from pathlib import Path

EPSILON = 0.3
TEMPERATURE = 0.05
SCENES = 24


def _expected(policy: str, scores: list[float], executed: int) -> float:
    """The propensity of candidate ``executed`` by the policy's formula, written out independently."""
    k = len(scores)
    best = scores.index(max(scores))  # the first of tied maxima, as the picker breaks ties
    if policy == "standard":
        return 1.0
    if policy in ("random", "uniform"):
        return 1.0 / k
    if policy == "epsilon-greedy":
        return (1.0 - EPSILON) * (executed == best) + EPSILON / k
    assert policy == "softmax"
    weights = [math.exp(s / TEMPERATURE) for s in scores]
    return weights[executed] / sum(weights)


def _lake_of(tmp_path: Path, policy: str) -> tuple[list[dict[str, Any]], dict[str, list[float]]]:
    cfg = replace(
        CellConfig(cell_id="cell-p", seed=5),
        policy=policy,  # type: ignore[arg-type]
        policy_epsilon=EPSILON,
        policy_temperature=TEMPERATURE,
    )
    write_cell_log(PickCell(cfg, render_colour=False).run(SCENES), tmp_path / policy / "logs", config=cfg)
    ingest([tmp_path / policy / "logs"], tmp_path / policy / "lake", options=IngestOptions(workers=1))
    lake = Lake(tmp_path / policy / "lake")
    candidates = lake.table("candidates", columns=["scene_id", "candidate_index", "score"]).to_pylist()
    scores: dict[str, list[float]] = defaultdict(list)
    for row in sorted(candidates, key=lambda r: (r["scene_id"], r["candidate_index"])):
        assert row["candidate_index"] == len(scores[row["scene_id"]])
        scores[row["scene_id"]].append(row["score"])
    columns = ["scene_id", "candidate_index", "policy", "propensity", "propensity_source"]
    picks = lake.table("picks", columns=[*columns, "policy_epsilon", "policy_temperature"])
    return picks.to_pylist(), scores


@pytest.mark.parametrize("policy", ["standard", "random", "uniform", "epsilon-greedy", "softmax"])
def test_each_policys_lake_holds_the_propensity_its_formula_gives(tmp_path: Path, policy: str) -> None:
    picks, scores = _lake_of(tmp_path, policy)
    assert len(picks) >= SCENES - 2
    for pick in picks:
        assert pick["policy"] == policy and pick["propensity_source"] == "logged"
        expected = _expected(policy, scores[pick["scene_id"]], pick["candidate_index"])
        assert pick["propensity"] == pytest.approx(expected, rel=1e-9)
        assert pick["policy_epsilon"] == (EPSILON if policy == "epsilon-greedy" else None)
        assert pick["policy_temperature"] == (TEMPERATURE if policy == "softmax" else None)
    if policy == "standard":  # the deterministic picker always takes the best logged score
        assert all(
            p["candidate_index"] == scores[p["scene_id"]].index(max(scores[p["scene_id"]])) for p in picks
        )
    if policy in ("epsilon-greedy", "softmax"):  # they explore: not always the best
        assert len({p["propensity"] for p in picks}) > 2


def test_a_seed_reproduces_an_exploration_log_and_uniform_is_random() -> None:
    def run(policy: str) -> list[tuple[int | None, float]]:
        cfg = replace(CellConfig(seed=11), policy=policy, policy_epsilon=0.5)  # type: ignore[arg-type]
        return [
            (s.executed.index if s.executed else None, s.propensity)
            for s in PickCell(cfg, render_colour=False).run(8)
        ]

    assert run("epsilon-greedy") == run("epsilon-greedy")
    assert run("uniform") == run("random")  # the alias draws the same picks


def _candidates(scores: list[float]) -> list[Candidate]:
    return [
        Candidate(i, 1, 0.0, 0.0, (0.0, 0.0, 1.0), (0.0, 0.0, 1.0), 0.0, 1, s) for i, s in enumerate(scores)
    ]


def test_epsilon_greedys_share_of_best_picks_is_within_binomial_error() -> None:
    scores = [0.2, 0.7, 0.5, 0.7, 0.1]  # a tie: the first best (index 1) is the greedy pick
    candidates, rng, n, eps = _candidates(scores), np.random.default_rng(3), 20_000, 0.2
    chosen = [choose(candidates, "epsilon-greedy", rng, epsilon=eps) for _ in range(n)]
    share = sum(c is not None and c.candidate.index == 1 for c in chosen) / n
    p = 1 - eps + eps / len(scores)
    assert abs(share - p) < 4 * math.sqrt(p * (1 - p) / n)
    logged = {c.candidate.index: c.propensity for c in chosen if c is not None}
    expected = {i: p if i == 1 else eps / len(scores) for i in range(len(scores))}
    assert logged == pytest.approx(expected, rel=1e-12)  # the tied second best (index 3) only explored


def test_softmax_draws_follow_the_propensities_it_logs() -> None:
    scores, temperature, n = [0.3, 0.5, 0.45, 0.1], 0.1, 20_000
    candidates, rng = _candidates(scores), np.random.default_rng(4)
    counts = np.zeros(len(scores))
    logged = {}
    for _ in range(n):
        choice = choose(candidates, "softmax", rng, temperature=temperature)
        assert choice is not None
        counts[choice.candidate.index] += 1
        logged[choice.candidate.index] = choice.propensity
    weights = np.exp(np.asarray(scores, dtype=np.float32).astype(np.float64) / temperature)
    p = weights / weights.sum()
    assert [logged[i] for i in range(len(scores))] == pytest.approx(list(p), rel=1e-12)
    assert np.all(np.abs(counts / n - p) < 4 * np.sqrt(p * (1 - p) / n))


def test_policy_parameters_are_checked_in_toml_and_on_the_command_line(tmp_path: Path) -> None:
    cfg = loads_config(CellConfig, 'policy = "softmax"\npolicy_temperature = 0.2\n', origin="cell.toml")
    assert (cfg.policy, cfg.policy_temperature) == ("softmax", 0.2)
    with pytest.raises(ConfigError, match=r"policy_epsilon"):
        loads_config(CellConfig, 'policy = "epsilon-greedy"\npolicy_epsilon = 1.5\n', origin="cell.toml")
    with pytest.raises(ConfigError, match=r"policy_temperature"):
        loads_config(CellConfig, "policy_temperature = 0.0\n", origin="cell.toml")
    base = ["simulate", "--config", "item-cell.toml", "--scenes", "2", "--out", str(tmp_path / "logs")]
    refused = CliRunner().invoke(app, [*base, "--policy", "softmax", "--epsilon", "0.1"])
    assert refused.exit_code == EXIT_USAGE
    assert "--epsilon is read by policy epsilon-greedy only" in refused.output
    done = CliRunner().invoke(app, [*base, "--policy", "epsilon-greedy", "--epsilon", "0.4"])
    assert done.exit_code == 0, done.output
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    picks = Lake(tmp_path / "lake").table("picks", columns=["policy", "policy_epsilon"]).to_pylist()
    assert picks == [{"policy": "epsilon-greedy", "policy_epsilon": 0.4}] * 2


def test_an_unknown_policy_is_refused_by_name() -> None:
    with pytest.raises(
        ConfigError, match=r"policy 'greedy' is not a policy of the cell; choose one of standard"
    ):
        choose(_candidates([0.1, 0.2]), "greedy", np.random.default_rng(0))
