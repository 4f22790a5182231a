"""The vertical slice on a simulated lake: split -> train shallow -> predict -> evaluate, by the CLI."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ModelError
from pickeval.lake import Lake
from pickeval.models import predict, read_predictions
from pickeval.models.contract import ModelInfo
from pickeval.models.predict import score_problem
from pickeval.schemas.results import PREDICTIONS

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def _run(*args: str) -> str:
    result = runner.invoke(app, list(args))
    assert result.exit_code == 0, result.output
    return result.output


def test_split_train_predict_evaluate_by_the_cli(lake_copy: Path, tmp_path: Path) -> None:
    lake = str(lake_copy)
    out = _run(
        "split",
        "--lake",
        lake,
        "--name",
        "blocks",
        "--strategy",
        "block",
        "--block-minutes",
        "5",
        "--shares",
        "0.5,0.25,0.25",
    )
    assert "split blocks (block)" in out
    config = tmp_path / "shallow.toml"
    config.write_text("[shallow]\nearly_stopping_rounds = 20\nn_estimators = 200\nlearning_rate = 0.1\n")
    ckpt = tmp_path / "ckpt"
    out = _run(
        "train", "shallow", "--lake", lake, "--split", "blocks", "--out", str(ckpt), "--config", str(config)
    )
    assert "validation: AUC" in out
    out = _run("predict", "--lake", lake, "--model", str(ckpt), "--split", "blocks")
    assert "predictions written" in out
    again = _run("predict", "--lake", lake, "--model", str(ckpt), "--split", "blocks")
    assert " 0 predictions written" in again
    out = _run("evaluate", "--lake", lake, "--models", str(ckpt), "--models", "oracle", "--replicates", "200")
    assert "baseline picker" in out and "p (DeLong)" in out and "failures among accepted picks" in out
    evaluated = runner.invoke(
        app, ["evaluate", "--lake", lake, "--models", str(ckpt), "--replicates", "200", "--json"]
    )
    report = json.loads(evaluated.stdout)  # the JSON alone: progress lines go to stderr
    assert report["split"] == "blocks" and report["role"] == "test" and report["rows"]


def test_predict_is_a_no_op_the_second_time(lake_copy: Path, shallow_checkpoint: Path) -> None:
    first = predict(lake_copy, shallow_checkpoint)
    files = sorted((lake_copy / "predictions").rglob("*.parquet"))
    assert first.written > 0 and all(f.name.startswith("pred-") for f in files)
    second = predict(lake_copy, shallow_checkpoint)
    assert (second.written, second.up_to_date) == (0, first.written + first.up_to_date)
    assert sorted((lake_copy / "predictions").rglob("*.parquet")) == files
    rows = read_predictions(lake_copy, first.model_id)
    assert rows.schema.names == PREDICTIONS.names
    assert rows.num_rows == len(set(rows.column("pick_id").to_pylist())) == first.written
    # Partitioned like the picks.
    picks = Lake(lake_copy).partitions("picks")
    assert set(Lake(lake_copy).partitions("predictions")) <= set(picks)


def test_bad_model_names_are_usage_errors(lake_copy: Path) -> None:
    result = runner.invoke(app, ["predict", "--lake", str(lake_copy), "--model", "no-such-model"])
    assert result.exit_code == 2 and "neither a built-in" in result.output


class _BrokenModel:
    """A model whose checkpoint gives NaN for every second pick."""

    info = ModelInfo(model_id="broken", name="broken", kind="shallow", score_kind="probability")

    def predict(self, lake: object, pick_ids: list[str]) -> tuple[list[str], np.ndarray]:
        scores = np.full(len(pick_ids), 0.5)
        scores[::2] = np.nan
        return pick_ids, scores


def test_predict_refuses_nan_scores_and_stores_nothing(lake_copy: Path) -> None:
    with pytest.raises(ModelError, match=r"NaN or infinite scores; the checkpoint is broken"):
        predict(lake_copy, _BrokenModel())  # type: ignore[arg-type]
    assert read_predictions(Lake(lake_copy), "broken").num_rows == 0


def test_score_problems_are_named() -> None:
    info = ModelInfo(model_id="m" * 16, name="m", kind="shallow", score_kind="probability")
    assert score_problem(info, ["a", "b"], ["a", "b"], np.array([0.2, 0.9])) == ""
    assert "NaN or infinite" in score_problem(info, ["a", "b"], ["a", "b"], np.array([0.2, np.inf]))
    assert "outside [0, 1]" in score_problem(info, ["a"], ["a"], np.array([1.5]))
    assert "wrong shapes" in score_problem(info, ["a", "b"], ["a", "b"], np.array([0.2]))
    assert "not asked for" in score_problem(info, ["a"], ["a", "a"], np.array([0.2, 0.3]))
