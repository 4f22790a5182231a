"""The README's main command: ``pickeval demo`` runs every step on the embedded synthetic cell."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE
from pickeval.lake import Lake
from pickeval.schemas.results import RESULT_TABLES

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


@pytest.mark.slow
def test_the_demo_runs_every_step_and_runs_again(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    result = runner.invoke(app, ["demo", "--out", str(out), "--scenes", "300"])
    assert result.exit_code == 0, result.output
    for step in range(1, 8):
        assert f"{step}/7 " in result.output
    lake = Lake(out / "lake")
    assert lake.table("picks").num_rows == 600
    assert lake.table("predictions", schema=RESULT_TABLES["predictions"]).num_rows > 0
    # one AUC line per model, the baseline first
    names = re.findall(r"^(picker|shallow|oracle)\s+0\.\d{3}", result.output, flags=re.M)
    assert names == ["picker", "shallow", "oracle"]
    assert "failures among accepted picks at 80% acceptance, shallow vs picker" in result.output
    # Again on the same folder: the same logs are skipped, the same model trained, nothing doubled.
    again = runner.invoke(app, ["demo", "--out", str(out), "--scenes", "300"])
    assert again.exit_code == 0, again.output
    assert "2 already in the lake" in again.output
    assert lake.table("picks").num_rows == 600


def test_the_demo_refuses_too_few_scenes() -> None:
    result = runner.invoke(app, ["demo", "--scenes", "50"])
    assert result.exit_code == EXIT_USAGE
