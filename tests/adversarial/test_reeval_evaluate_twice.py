"""Issue 20, N21: `evaluate --models A --models A` (or two copies of one checkpoint) stored every metric
twice. It is refused with one line before anything is scored, because a run's rows are keyed by model
id: two names of one model would leave one set of rows under whichever name came first. The report
refuses it the same way (it would draw one model twice under two names).
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE, ConfigError
from pickeval.evaluate import EvaluationOptions, evaluate_models
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.reports import build_report

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
QUICK = EvaluationOptions(n_replicates=50)


def test_one_model_named_twice_is_refused_before_anything_is_stored(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    copy = shutil.copytree(shallow_checkpoint, tmp_path / "copy-of-shallow")
    cases: list[tuple[list[str | Path], str]] = [
        ([shallow_checkpoint, shallow_checkpoint], f"--models {shallow_checkpoint} twice"),
        ([shallow_checkpoint, "oracle", copy], f"--models {shallow_checkpoint} and {copy}"),
    ]
    for models, said in cases:
        with pytest.raises(ConfigError, match="the same model") as err:
            evaluate_models(lake_copy, models, options=QUICK)
        assert str(err.value).startswith(said) and "name each model once" in str(err.value)
    args = ["evaluate", "--lake", str(lake_copy), "--replicates", "50"]
    refused = runner.invoke(app, [*args, "--models", str(shallow_checkpoint), "--models", str(copy)])
    assert refused.exit_code == EXIT_USAGE
    assert len(refused.output.strip().splitlines()) == 1 and "the same model" in refused.output
    assert (
        not (lake_copy / "evaluations").exists() or not read_result(Lake(lake_copy), "evaluations").num_rows
    )
    once = evaluate_models(lake_copy, [shallow_checkpoint], options=QUICK)
    rows = read_result(Lake(lake_copy), "evaluations").to_pylist()
    keys = [(r["model_id"], r["metric"], r["method"], r["slice_column"], r["slice_value"]) for r in rows]
    assert once.stored and len(keys) == len(set(keys))  # every metric stored once


def test_the_report_refuses_one_model_named_twice(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    copy = shutil.copytree(shallow_checkpoint, tmp_path / "copy-of-shallow")
    run = evaluate_models(lake_copy, [shallow_checkpoint], options=QUICK)
    with pytest.raises(ConfigError, match="the same model"):
        build_report(lake_copy, [shallow_checkpoint, copy], run_id=run.run_id)
    out = tmp_path / "report.md"
    args = ["report", "--lake", str(lake_copy), "--out", str(out), "--format", "md"]
    refused = runner.invoke(
        app, [*args, "--models", str(shallow_checkpoint), "--models", str(shallow_checkpoint)]
    )
    assert refused.exit_code == EXIT_USAGE and "the same model" in refused.output and not out.exists()
    assert build_report(lake_copy, [shallow_checkpoint], run_id=run.run_id).sections
