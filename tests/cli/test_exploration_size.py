"""`pickeval exploration-size`: the metrics layer's answer on the command line, refusals as usage errors."""

from __future__ import annotations

import math

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE
from pickeval.metrics import epsilon_greedy_ess_per_scene, exploration_size

runner = CliRunner()


def test_exploration_size_prints_the_scenes_and_exploration_picks_of_the_metric() -> None:
    result = runner.invoke(
        app, ["exploration-size", "--rate", "0.006", "--change", "1", "--relative", "--epsilon", "0.1",
              "--candidates", "20", "--agreement", "0.05"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    ratio = epsilon_greedy_ess_per_scene(0.1, candidates=20, agreement=0.05)
    size = exploration_size(0.006, 0.006, ess_per_scene=ratio, exploring_share=0.1)
    assert f"logged scenes needed: {math.ceil(size.scenes):,}" in result.output
    assert (
        f"exploration picks among them (epsilon 0.1): {math.ceil(size.exploration_picks):,}" in result.output
    )
    assert "rate 0.006 -> 0.012 (change +0.006), two-sided alpha 0.05, power 0.8" in result.output


def test_exploration_size_from_a_logs_ess_per_scene_and_a_noisy_reference() -> None:
    result = runner.invoke(
        app, ["exploration-size", "--rate", "0.1", "--change", "0.01", "--ess-per-scene", "0.5",
              "--reference-picks", "1000"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "logged scenes needed: never (the reference's own noise hides the change)" in result.output
    assert "exploration picks" not in result.output


@pytest.mark.parametrize(
    ("args", "line"),
    [
        (
            ["--epsilon", "0.1", "--ess-per-scene", "0.1"],
            "error: --ess-per-scene or --epsilon: give exactly one",
        ),
        ([], "error: --ess-per-scene or --epsilon: give exactly one"),
        (["--epsilon", "0.0"], "error: exploration-size: epsilon must lie in (0, 1]"),
        (["--epsilon", "0.1", "--estimator", "dr"], "error: --estimator 'dr': choose one of snips, ips"),
        (["--epsilon", "0.1", "--power", "1.2"], "error: exploration-size: power must lie in (0, 1)"),
    ],
)
def test_exploration_size_refuses_in_one_line_with_exit_2(args: list[str], line: str) -> None:
    result = runner.invoke(app, ["exploration-size", "--rate", "0.1", "--change", "0.05", *args])
    assert result.exit_code == EXIT_USAGE, result.output
    assert result.output.strip().startswith(line), result.output
    assert len(result.output.strip().splitlines()) == 1
