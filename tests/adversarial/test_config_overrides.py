"""Hostile command-line options: checked like a config file's values, and named as the command line's."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE

if TYPE_CHECKING:
    from pathlib import Path


def _young_lake(tmp_path: Path) -> Path:
    """A lake that holds a table folder and no rows yet (a folder that is no lake is refused first)."""
    (tmp_path / "lake" / "picks").mkdir(parents=True)
    return tmp_path / "lake"


@pytest.mark.parametrize(
    ("options", "fragment"),
    [
        (["--crop-size", "8"], "command line: crop_size must be an integer in 16..2048, got 8"),
        (["--crop-size", "100000"], "command line: crop_size must be an integer in 16..2048, got 100000"),
        (["--padding", "-1"], "command line: padding_px must be an integer in 0..1000, got -1"),
        (["--workers", "5000"], "command line: workers must be an integer in 1..1024, got 5000"),
    ],
)
def test_feature_options_are_checked(tmp_path: Path, options: list[str], fragment: str) -> None:
    result = CliRunner().invoke(app, ["features", "--lake", str(_young_lake(tmp_path)), *options])
    assert result.exit_code == EXIT_USAGE
    assert fragment in " ".join(result.output.split())


def test_a_feature_option_overrides_a_bad_file_value_only_where_given(tmp_path: Path) -> None:
    config = tmp_path / "features.toml"
    config.write_text("crop_size = 96\npadding_px = 5000\n")
    result = CliRunner().invoke(
        app, ["features", "--lake", str(_young_lake(tmp_path)), "--config", str(config), "--crop-size", "128"]
    )
    assert result.exit_code == EXIT_USAGE
    assert f"{config}: padding_px must be an integer in 0..1000, got 5000" in " ".join(result.output.split())


@pytest.mark.parametrize(
    ("options", "fragment"),
    [
        (
            ["--policy", "greedy"],
            "command line: policy must be one of standard, random, uniform, epsilon-greedy, softmax, "
            'got "greedy"',
        ),
        (["--seed", "-1"], "command line: seed must be an integer in 0..9223372036854775807, got -1"),
    ],
)
def test_simulate_options_are_checked(tmp_path: Path, options: list[str], fragment: str) -> None:
    result = CliRunner().invoke(
        app,
        ["simulate", "--config", "item-cell.toml", "--scenes", "1", "--out", str(tmp_path), *options],
    )
    assert result.exit_code == EXIT_USAGE
    assert fragment in " ".join(result.output.split())
    assert not any(tmp_path.iterdir())  # refused before any log was written
