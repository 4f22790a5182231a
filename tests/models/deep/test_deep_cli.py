"""The deep model end to end through the command line: train deep, predict, evaluate, ablate."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError, ModelError
from pickeval.evaluate.ablate import load_plan, run_plan
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.models.checkpoint import read_checkpoint
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()

TINY_RANDOM = """
[deep]
name = "deep-cli"
checkpoint_every_s = 0.0
[deep.encoder]
dim = 32
depth = 1
heads = 2
patch_size = 8
class_embed_dim = 8
[deep.finetune]
init = "random"
crop_size = 32
image_size = 32
pick_embed_dim = 16
head_hidden = 16
epochs = 1
batch_size = 32
augment = false
"""


def test_train_deep_then_predict_and_evaluate(crops_lake: Path, tmp_path: Path) -> None:
    lake = copy_lake(crops_lake, tmp_path / "lake", tables=(*COPIED, "splits", "crops"))
    config = tmp_path / "deep.toml"
    config.write_text(TINY_RANDOM)
    out = tmp_path / "ckpt"
    args = ["train", "deep", "--lake", str(lake), "--split", "default", "--out", str(out)]
    result = runner.invoke(app, [*args, "--config", str(config)])
    assert result.exit_code == 0, result.output
    assert "validation: AUC" in result.output and "encoder from random" in result.output
    assert read_checkpoint(out).kind == "deep"
    result = runner.invoke(app, ["predict", "--lake", str(lake), "--model", str(out), "--split", "default"])
    assert result.exit_code == 0, result.output
    assert "predictions written" in result.output
    result = runner.invoke(app, ["evaluate", "--lake", str(lake), "--models", str(out), "--replicates", "20"])
    assert result.exit_code == 0, result.output
    assert "deep-cli" in result.output
    # A finetuning that needs a pretraining it was not given says how to give one.
    shipped = runner.invoke(
        app, [*args[:-1], str(tmp_path / "other"), "--config", "tiny", "--stage", "finetune"]
    )
    assert shipped.exit_code == 2 and "needs --pretrained" in shipped.output


def test_an_ablation_plan_writes_rows_and_a_table(crops_lake: Path, tmp_path: Path) -> None:
    lake = copy_lake(crops_lake, tmp_path / "lake", tables=(*COPIED, "splits", "crops"))
    base = tmp_path / "base.toml"
    base.write_text(TINY_RANDOM)
    plan_path = tmp_path / "plan.toml"
    plan_path.write_text(
        'name = "tiny-plan"\nsplit = "default"\nconfig = "base.toml"\n'
        '[[variants]]\nname = "default"\naxis = "reference"\n'
        '[[variants]]\nname = "mean pooling"\naxis = "token weighting"\nfinetune.pooling = "mean"\n'
    )
    plan = load_plan(plan_path)
    assert [v.config.finetune.pooling for v in plan.variants] == ["cross_attention", "mean"]
    result = run_plan(lake, plan, out=tmp_path / "out", n_replicates=20)
    table = (tmp_path / "out" / "ablations.md").read_text()
    assert "| token weighting | mean pooling |" in table and "(default)" in table
    rows = result.rows()
    assert rows[0]["p"] is None and 0.0 <= rows[1]["p"] <= 1.0
    stored = read_result(Lake(lake), "evaluations")
    assert set(result.model_ids.values()) <= set(stored.column("model_id").to_pylist())
    # A second run reuses the trained variants and finds its evaluation stored.
    again = run_plan(lake, plan, out=tmp_path / "out", n_replicates=20)
    assert again.run.run_id == result.run.run_id and again.seconds == result.seconds


def test_a_plan_asking_for_crops_the_lake_lacks_is_refused(crops_lake: Path, tmp_path: Path) -> None:
    base = tmp_path / "base.toml"
    base.write_text(TINY_RANDOM)
    plan_path = tmp_path / "plan.toml"
    plan_path.write_text(
        'split = "default"\nconfig = "base.toml"\n'
        '[[variants]]\nname = "default"\n'
        '[[variants]]\nname = "global"\nfinetune.variant = "global"\n'
    )
    with pytest.raises(ModelError, match=r"global view.*global_view = true"):
        run_plan(crops_lake, load_plan(plan_path), out=tmp_path / "out")
    assert not (tmp_path / "out" / "variants").exists()


def test_the_shipped_cpu_plan_loads() -> None:
    from importlib import resources

    plan = load_plan(str(resources.files("pickeval.models.deep") / "configs" / "ablations-cpu.toml"))
    names = [v.name for v in plan.variants]
    assert plan.default == "default" and len(names) >= 15
    assert {"no pretraining", "frozen encoder", "stacked channels", "global view", "144 px", "224 px"} <= set(
        names
    )


def test_the_shipped_plan_loads_by_its_name(tmp_path: Path) -> None:
    plan = load_plan("ablations-cpu.toml")
    assert len(plan.variants) == 21
    with pytest.raises(ConfigError):
        load_plan(tmp_path / "ablations-cpu.toml")  # a path is a path: missing, not the shipped one
