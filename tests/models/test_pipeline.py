"""The vertical slice on a simulated lake: split -> train shallow -> predict -> evaluate, by the CLI."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.lake import Lake
from pickeval.models import predict, read_predictions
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
    report = json.loads(
        _run("evaluate", "--lake", lake, "--models", str(ckpt), "--replicates", "200", "--json")
    )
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


def test_bad_model_names_fail_with_exit_code_1(lake_copy: Path) -> None:
    result = runner.invoke(app, ["predict", "--lake", str(lake_copy), "--model", "no-such-model"])
    assert result.exit_code == 1 and "neither a built-in" in result.output
