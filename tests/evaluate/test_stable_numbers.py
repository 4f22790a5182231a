"""Issue 19, case 5: the same data, models and settings give the same numbers in every run, table
and page; the settings (bootstrap seed and replicates) are stored with the run and printed; the
scores a worker computed are evaluated as they are (`evaluate_predictions`)."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError
from pickeval.evaluate import (
    EvaluationOptions,
    ModelScores,
    evaluate_models,
    evaluate_predictions,
    read_run,
    stored_scores,
)
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.models import ModelInfo, OracleModel, load_model
from pickeval.models.training_picks import TrainingPicks, training_picks_of
from pickeval.reports import RunRows, build_report, find_run, report_from_rows
from pickeval.reports.cards import ModelCard, model_card
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    import numpy as np
    from numpy.typing import NDArray

    from pickeval.evaluate import EvaluationRun

runner = CliRunner()
OPTIONS = EvaluationOptions(n_replicates=100, seed=7)


def _numbers(run: EvaluationRun, model_id: str) -> dict[tuple[str, str, str, str], tuple[object, ...]]:
    """Every stored number of one model in a run (the settings and overlap rows aside)."""
    return {
        (r.metric, r.method, r.slice_column, r.slice_value): (r.value, r.low, r.high, r.n)
        for r in run.rows
        if r.model_id == model_id and not r.metric.startswith(("setting.", "training_overlap."))
    }


def test_a_models_numbers_do_not_depend_on_the_other_models_of_the_run(
    lake_copy: Path, shallow_checkpoint: Path
) -> None:
    together = evaluate_models(lake_copy, [shallow_checkpoint, "oracle"], options=OPTIONS)
    alone = evaluate_models(lake_copy, [shallow_checkpoint], options=OPTIONS)
    reordered = evaluate_models(lake_copy, ["oracle", shallow_checkpoint], options=OPTIONS)
    assert len({together.run_id, alone.run_id, reordered.run_id}) == 3
    shallow = together.models[1].model_id
    for model_id in ("picker", shallow):
        numbers = _numbers(together, model_id)
        assert any(k[0] == "auc" and k[1] == "scene_bootstrap" for k in numbers)
        assert any(k[0].startswith("failure_rate.") for k in numbers)
        assert _numbers(alone, model_id) == numbers == _numbers(reordered, model_id)
    # the seed is used: another seed moves the bootstrap intervals, and the run says which it used
    other = evaluate_models(
        lake_copy, [shallow_checkpoint], options=EvaluationOptions(n_replicates=100, seed=8)
    )
    boot = together.metric(shallow, "auc", method="scene_bootstrap")
    moved = other.metric(shallow, "auc", method="scene_bootstrap")
    assert (boot.low, boot.high) != (moved.low, moved.high) and boot.value == moved.value
    stored = {
        r["metric"]: r["value"]
        for r in read_run(lake_copy, other.run_id).to_pylist()
        if r["metric"].startswith("setting.")
    }
    assert stored["setting.seed"] == 8 and stored["setting.n_replicates"] == 100
    assert together.to_json()["settings"]["seed"] == 7


def test_scores_computed_elsewhere_give_the_numbers_of_the_model_itself(
    lake_copy: Path, shallow_checkpoint: Path
) -> None:
    """What reeval does: a worker scored the checkpoint; the scores are evaluated as given."""
    lake = Lake(lake_copy)
    members = [str(p) for p in read_split(lake, "default", role="test").column("pick_id").to_pylist()]
    model = load_model(shallow_checkpoint)
    ids, scores = model.predict(lake, members)
    worker = ModelScores(model.info, dict(zip(ids, scores.tolist(), strict=True)), training_picks_of(model))
    assert read_result(lake, "predictions").num_rows == 0
    run = evaluate_predictions(
        lake,
        [worker],
        baseline=stored_scores(lake, "picker", members),
        split="default",
        members=members,
        options=OPTIONS,
    )
    assert run.stored
    # the worker's scores were written once, beside the picker's
    rows = read_result(lake, "predictions").to_pylist()
    assert sum(r["model_id"] == model.info.model_id for r in rows) == len(ids)
    direct = evaluate_models(lake_copy, [shallow_checkpoint], options=OPTIONS)
    assert direct.run_id == run.run_id and not direct.stored  # the very same run, found stored


def test_a_report_prefers_the_run_of_exactly_its_models_and_states_its_settings(
    lake_copy: Path, shallow_checkpoint: Path
) -> None:
    alone = evaluate_models(lake_copy, [shallow_checkpoint], options=OPTIONS)
    time.sleep(1.1)  # a newer run holding more models (created_at has whole seconds)
    evaluate_models(lake_copy, [shallow_checkpoint, "oracle"], options=EvaluationOptions(n_replicates=60))
    model_id = alone.models[1].model_id
    assert find_run(Lake(lake_copy), [model_id], "picker") == alone.run_id
    report = build_report(lake_copy, [shallow_checkpoint])
    assert alone.run_id in report.subtitle and "100 replicates, seed 7" in report.subtitle


def test_a_report_never_evaluates(lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"a report never evaluates: run `pickeval evaluate --lake "):
        build_report(lake_copy, [shallow_checkpoint, "oracle"])
    out = tmp_path / "r.html"
    args = ["report", "--lake", str(lake_copy), "--models", str(shallow_checkpoint), "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 2 and "pickeval evaluate" in result.output and not out.exists()
    assert not (lake_copy / "evaluations").exists() and not (lake_copy / "predictions").exists()
    # after `pickeval evaluate`, the same command writes the report
    evaluated = runner.invoke(
        app, ["evaluate", "--lake", str(lake_copy), "--models", str(shallow_checkpoint), "--replicates", "50"]
    )
    assert evaluated.exit_code == 0, evaluated.output
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert out.exists()


class _HalfOracle:
    """The oracle on every other pick only: a model without inputs for some picks."""

    info = ModelInfo("half-oracle", "half", "oracle", "probability")
    training_picks = TrainingPicks()

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        return OracleModel().predict(lake, list(pick_ids)[::2])


def test_picks_a_model_could_not_score_shrink_the_run_and_the_report_says_so(lake_copy: Path) -> None:
    run = evaluate_models(lake_copy, [_HalfOracle()], options=OPTIONS)
    asked = run.metric("picker", "picks.asked").value
    assert asked is not None and run.metric("half-oracle", "picks.scored").value == run.n < asked
    assert run.metric("picker", "picks.scored").value == asked
    rows = RunRows(read_run(lake_copy, run.run_id))
    report = report_from_rows(rows, [model_card("picker"), ModelCard("half-oracle", "half", "oracle")])
    expected = f"compared on the {run.n} of {int(asked)} picks all of them scored (scored: half {run.n})"
    assert expected in report.subtitle
