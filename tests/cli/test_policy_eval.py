"""`pickeval policy-eval`: the picker as a target on an exploration log, refusals with their exit codes."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_USAGE
from pickeval.evaluate.policy_rows import read_policy_run
from pickeval.lake import Lake
from tests.evaluate._bandit_lake import write_bandit_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_policy_eval_prints_the_picker_beside_the_log_and_stores_the_rows(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=300, epsilon=1.0)
    result = runner.invoke(app, ["policy-eval", "--lake", str(log.root), "--replicates", "50"])
    assert result.exit_code == 0, result.output
    assert "300 logged scenes of 1 sources (logging policy uniform), rule argmax" in result.output
    assert "picker as the picker: 300 scenes" in result.output
    assert "  dr: not estimated (picker's score is no probability; pass --reward-model)" in result.output
    assert "  success: snips " in result.output and "; logged " in result.output
    rows = read_policy_run(Lake(log.root))
    assert set(rows["model_id"].to_pylist()) == {"picker", "logging"}
    again = runner.invoke(app, ["policy-eval", "--lake", str(log.root), "--replicates", "50", "--json"])
    assert again.exit_code == 0, again.output
    assert json.loads(again.output)["run_id"] == rows["run_id"][0].as_py()


def test_policy_eval_refuses_a_deterministic_log_with_exit_1_in_one_line(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=40, epsilon=0.0)
    result = runner.invoke(app, ["policy-eval", "--lake", str(log.root)])
    assert result.exit_code == EXIT_FAILED, result.output
    assert result.output.startswith("error: ") and len(result.output.strip().splitlines()) == 1
    assert "no support: the logging policy chose deterministically" in result.output


def test_policy_eval_refuses_a_threshold_rule_without_a_threshold_with_exit_2(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=40, epsilon=0.5)
    result = runner.invoke(app, ["policy-eval", "--lake", str(log.root), "--rule", "threshold"])
    assert result.exit_code == EXIT_USAGE, result.output
    assert "--threshold goes with --rule threshold" in result.output
