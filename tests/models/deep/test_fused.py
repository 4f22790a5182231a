"""The fused model (``kind = "fused"``): the deep network with the shallow model's expert features in
its head. Its inputs pass the same allow-list, its checkpoint the same contract, and it goes through
predict, evaluate, report and reeval as every model kind."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

import numpy as np
import torch
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError, ModelError
from pickeval.lake import Lake
from pickeval.models import load_model
from pickeval.models.checkpoint import read_checkpoint
from pickeval.models.contract import feature_matrix
from pickeval.models.deep.inputs import (
    PickFeatures,
    expert_feature_names,
    expert_features,
    model_feature_names,
    pick_feature_names,
)
from pickeval.models.deep.model import WEIGHTS_FILE, DeepModel, build_net
from pickeval.models.deep.train import train_deep, train_fused
from pickeval.models.shallow import ShallowConfig
from tests.models.deep.conftest import tiny_config
from tests.models.deep.test_deep_cli import TINY_RANDOM
from tests.models.deep.test_finetune import _rewrite
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_the_expert_inputs_are_the_shallow_models_through_the_allow_list() -> None:
    config = tiny_config(kind="fused")
    assert config.fused.features == ShallowConfig().features
    with pytest.raises(ConfigError, match=r"fused.features: column\(s\) duration reveal the pick's outcome"):
        tiny_config(kind="fused", **{"fused.features": ["cups_on_target", "duration"]})
    with pytest.raises(ConfigError, match=r"fused.features: column\(s\) pixel_u of 'features' are not model"):
        tiny_config(kind="fused", **{"fused.features": ["pixel_u"]})
    names = expert_feature_names(config.fused.features)
    assert "semantic_class" not in names and "semantic_class=0" in names and "semantic_class=8" in names
    assert model_feature_names(config)[: len(pick_feature_names(16))] == pick_feature_names(16)


def test_a_categorical_feature_is_one_hot_and_a_missing_row_is_missing(crops_lake: Path) -> None:
    lake = Lake(crops_lake)
    ids = lake.table("picks", columns=["pick_id"]).column(0).to_pylist()[:20]
    values = expert_features(lake, [*ids, "no-such-pick"], ["semantic_class", "cups_on_target"])
    truth = feature_matrix(lake, ids, names=["semantic_class", "cups_on_target"])
    by_id = dict(zip(truth.pick_ids, truth.values, strict=True))
    for k, pid in enumerate(ids):
        cls, on_target = by_id[pid]
        assert values[k, int(cls)] == 1 and values[k, :9].sum() == 1
        assert values[k, 9] == on_target
    assert np.isnan(values[-1]).all()


def test_the_head_reads_the_expert_part_and_the_query_does_not() -> None:
    config = tiny_config(kind="fused", **{"finetune.pooling": "mean"})
    net = build_net(config).eval()
    n_pick, n_expert = len(pick_feature_names(16)), len(expert_feature_names(config.fused.features))
    first_pick, first_expert = net.pick_embed[0], net.expert_embed[0]  # type: ignore[index]
    assert isinstance(first_pick, torch.nn.Linear) and isinstance(first_expert, torch.nn.Linear)
    assert (first_pick.in_features, first_expert.in_features) == (2 * n_pick, 2 * n_expert)
    # The standardised vector is laid out as the network splits it: pick values, flags, expert ones.
    raw = PickFeatures(["a"], np.arange(n_pick + n_expert, dtype=np.float32)[None])
    raw.values[0, n_pick] = np.nan
    x = raw.standardised(
        np.zeros(n_pick + n_expert, np.float32), np.ones(n_pick + n_expert, np.float32), parts=(n_pick,)
    )
    assert x[0, n_pick - 1] == n_pick - 1 and x[0, 2 * n_pick] == 0 and x[0, 2 * n_pick + n_expert] == 1
    images = {m: torch.zeros(2, 3 if m == "rgb" else 1, 32, 32) for m in config.finetune.modalities}
    features = torch.zeros(2, 2 * (n_pick + n_expert))
    base = net(images, features)
    features[1, 2 * n_pick] = 3.0  # one expert feature of the second pick
    moved = net(images, features)
    assert moved[0] == base[0] and moved[1] != base[1]


def test_a_tiny_fused_model_trains_saves_and_predicts(crops_lake: Path, tmp_path: Path) -> None:
    out = tmp_path / "fused"
    model = train_fused(crops_lake, split="default", out=out, config=tiny_config(**{"finetune.epochs": 1}))
    assert isinstance(model, DeepModel) and model.info.kind == "fused"
    meta = read_checkpoint(out, weights=[WEIGHTS_FILE])  # every weight file listed and hashed
    assert meta.kind == "fused" and WEIGHTS_FILE in meta.files
    assert meta.extra["feature_names"] == list(model_feature_names(model.config))
    lake = Lake(crops_lake)
    ids = lake.table("picks", columns=["pick_id"]).column(0).to_pylist()
    ids_a, scores_a = model.predict(lake, ids)
    loaded = load_model(out)
    assert isinstance(loaded, DeepModel) and loaded.info.kind == "fused"
    ids_b, scores_b = loaded.predict(lake, ids)
    assert ids_a == ids_b and len(ids_a) > 0.9 * len(ids)
    np.testing.assert_allclose(scores_a, scores_b, rtol=1e-6)
    # A fused checkpoint whose config says deep (another writer's) is refused with the fix.
    deep_toml = model.meta.config_toml.replace('kind = "fused"', 'kind = "deep"')
    assert deep_toml != model.meta.config_toml
    with pytest.raises(
        ModelError, match=r"a 'fused' checkpoint whose config says kind = 'deep'.*train fused"
    ):
        DeepModel.load(_rewrite(out, tmp_path / "relabelled", config_toml=deep_toml))


def test_a_deep_config_named_to_train_deep_stays_deep(crops_lake: Path, tmp_path: Path) -> None:
    model = train_deep(
        crops_lake, split="default", out=tmp_path / "deep", config=tiny_config(**{"finetune.epochs": 1})
    )
    assert isinstance(model, DeepModel) and model.info.kind == "deep" and model.net.expert_embed is None


TINY_FUSED = (
    TINY_RANDOM.replace('name = "deep-cli"', 'name = "fused-cli"\nkind = "fused"')
    + "[deep.fused]\nembed_dim = 16\n"
)


def test_train_fused_then_predict_evaluate_report_and_reeval(
    crops_lake: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    lake = copy_lake(crops_lake, tmp_path / "lake", tables=(*COPIED, "splits", "crops"))
    config = tmp_path / "fused.toml"
    config.write_text(TINY_FUSED)
    out = tmp_path / "checkpoints" / "fused"
    args = ["--lake", str(lake), "--split", "default", "--out", str(out), "--config", str(config)]
    refused = runner.invoke(app, ["train", "deep", *args])
    assert refused.exit_code == 2 and "train it with `train fused`" in refused.output
    result = runner.invoke(app, ["train", "fused", *args])
    assert result.exit_code == 0, result.output
    assert "validation: AUC" in result.output and read_checkpoint(out).kind == "fused"
    result = runner.invoke(app, ["predict", "--lake", str(lake), "--model", str(out), "--split", "default"])
    assert result.exit_code == 0, result.output
    models = ["--models", str(out), "--models", str(shallow_checkpoint)]
    result = runner.invoke(app, ["evaluate", "--lake", str(lake), *models, "--replicates", "20"])
    assert result.exit_code == 0, result.output
    assert "fused-cli" in result.output
    md = tmp_path / "report.md"
    result = runner.invoke(app, ["report", "--lake", str(lake), *models, "--out", str(md)])
    assert result.exit_code == 0, result.output
    assert "fused-cli" in md.read_text()
    tree = tmp_path / "checkpoints"
    result = runner.invoke(
        app, ["reeval", "--lake", str(lake), "--checkpoints", str(tree), "--json", "--replicates", "20"]
    )
    assert result.exit_code == 0, result.output
    (entry,) = json.loads(result.stdout)["checkpoints"]
    assert entry["auc"] is not None


def test_the_shipped_fused_config_is_cpu_small_with_the_native_view() -> None:
    from pickeval.models.deep.config import load_deep_config

    fused, small = load_deep_config("fused-cpu-small"), load_deep_config("cpu-small")
    assert fused.kind == "fused" and "native" in fused.finetune.modalities
    assert fused.encoder == small.encoder and fused.pretrain == small.pretrain
    assert fused.finetune.crop_size == fused.finetune.image_size == small.finetune.image_size
