"""The README's main command: ``pickeval demo`` runs every step on the embedded synthetic cell
(here ``--quick``: the same path on a few hundred scenes)."""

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
    result = runner.invoke(app, ["demo", "--quick", "--out", str(out)])
    assert result.exit_code == 0, result.output
    for step in range(1, 9):
        assert f"{step}/8 " in result.output
    lake = Lake(out / "lake")
    assert lake.table("picks").num_rows == 500
    assert lake.table("predictions", schema=RESULT_TABLES["predictions"]).num_rows > 0
    # one AUC line per model, the baseline first
    names = re.findall(r"^(picker|shallow|deep-tiny|oracle)\s+0\.\d{3}", result.output, flags=re.M)
    assert names == ["picker", "shallow", "deep-tiny", "oracle"]
    assert "6/8 trained the deep model into" in result.output
    assert "failures among accepted picks at 80% acceptance, shallow vs picker" in result.output
    # the report: its path and headline numbers printed, the page and its Markdown written
    assert f"8/8 report: {(out / 'report.html').resolve()}" in result.output
    for model in ("shallow", "deep-tiny"):
        assert re.search(
            rf"^  {model}: AUC 0\.\d{{3}} \(95% .*ΔAUC [-+]0\.\d{{3}} vs picker", result.output, flags=re.M
        )
    page = (out / "report.html").read_text()
    assert page.startswith("<!DOCTYPE html>") and page.count("<img ") >= 5
    assert (out / "report.md").read_text().startswith("# Model comparison")
    # Again on the same folder: the same logs are skipped, the same model trained, nothing doubled.
    again = runner.invoke(app, ["demo", "--quick", "--out", str(out)])
    assert again.exit_code == 0, again.output
    assert "2 already in the lake" in again.output
    assert lake.table("picks").num_rows == 500
    assert "(already stored)" in again.output  # the same evaluation run, not a second one


def test_the_demo_refuses_too_few_scenes() -> None:
    result = runner.invoke(app, ["demo", "--scenes", "50"])
    assert result.exit_code == EXIT_USAGE
    assert "at least 300" in result.output
    quick = runner.invoke(app, ["demo", "--quick", "--scenes", "50"])
    assert quick.exit_code == EXIT_USAGE and "at least 150 with --quick" in quick.output
