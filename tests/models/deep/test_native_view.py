"""The native-resolution view as a modality of the deep model: its input is the crops table's native
row (or the same pixels cut from the scene while augmenting), its patch projection starts from the
pretrained RGB one, a tiny model trains and predicts with it, and an ablation drops it."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

import numpy as np
import torch
from safetensors.torch import load_file

from pickeval.errors import ConfigError, ModelError
from pickeval.evaluate.ablate import load_plan, run_plan
from pickeval.features import FeatureConfig, compute_features
from pickeval.features.crop_table import native_sample
from pickeval.features.depth import depth_to_mm
from pickeval.features.scene import SceneObservation
from pickeval.lake import Lake
from pickeval.models import load_model
from pickeval.models.deep.data import NativeRows, _picks, _scene_facts, crop_files, cut_native, selections
from pickeval.models.deep.finetune import ENCODER_FILE, initial_net
from pickeval.models.deep.model import DeepModel
from pickeval.models.deep.train import train_deep
from tests.models.deep.conftest import CROP_SIZE, tiny_config
from tests.models.deep.test_finetune import _pretraining
from tests.support.model_lake import COPIED, copy_lake, shared

if TYPE_CHECKING:
    from pathlib import Path

WITH_NATIVE = ["rgb", "depth", "pick_location", "native"]


@pytest.fixture(scope="session")
def native_lake(crops_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The crops lake with the native view added by a second, incremental `features` run."""

    def make() -> Path:
        out = tmp_path_factory.mktemp("native") / "lake"
        lake = copy_lake(crops_lake, out, tables=(*COPIED, "splits", "crops", "scene_images"))
        compute_features(lake, FeatureConfig(crop_size=CROP_SIZE, native_view=True, workers=1))
        return lake

    return shared("native_lake", make)


def test_the_config_refuses_a_resampled_or_stacked_native_view() -> None:
    with pytest.raises(ConfigError, match=r"never resampled: set finetune.image_size = finetune.crop_size"):
        tiny_config(**{"finetune.modalities": WITH_NATIVE, "finetune.image_size": 64})
    with pytest.raises(ConfigError, match="drop 'native'"):
        tiny_config(**{"finetune.modalities": ["rgb", "native"], "finetune.stacked": True})


def test_a_lake_without_native_crops_is_refused_with_the_features_setting(
    crops_lake: Path, tmp_path: Path
) -> None:
    config = tiny_config(**{"finetune.modalities": WITH_NATIVE})
    with pytest.raises(ModelError, match=r"holds no native crops of 32 px.*native_view = true"):
        train_deep(crops_lake, split="default", out=tmp_path / "m", config=config)


def test_the_table_and_the_augmenting_path_give_the_same_native_input(native_lake: Path) -> None:
    lake = Lake(native_lake)
    settings = tiny_config(**{"finetune.modalities": WITH_NATIVE}).finetune
    (_, native_selection) = [s for s, _ in selections(settings)]
    assert native_selection.variant == "native" and crop_files(lake, native_selection)
    scenes = lake.scene_images()
    picks_table = lake.table("picks", columns=["pick_id", "scene_id"]).to_pylist()[:12]
    picks = _picks(lake, {r["pick_id"] for r in picks_table})
    intrinsics, segments = _scene_facts(lake, {r["scene_id"] for r in picks_table})
    rows = NativeRows(lake, native_selection, [r["pick_id"] for r in picks_table])
    compared = 0
    for row in picks_table:
        scene = scenes.load([row["scene_id"]])[row["scene_id"]]
        obs = SceneObservation(
            scene_id=row["scene_id"],
            intrinsics=intrinsics.get(row["scene_id"]),
            rgb=scene.rgb,
            depth_mm=depth_to_mm(scene.depth) if scene.depth is not None else None,
            instances=scene.instances,
            segment_class=segments.get(row["scene_id"], {}),
        )
        sample = native_sample(picks[row["pick_id"]], obs)
        from_table = rows.input(row["pick_id"], row["scene_id"])
        if isinstance(sample, str) or from_table is None:
            continue
        from_scene = cut_native(sample, CROP_SIZE)
        assert from_scene is not None and from_table.shape == (4, CROP_SIZE, CROP_SIZE)
        np.testing.assert_array_equal(from_table, from_scene)
        compared += 1
    assert compared >= 10


def test_the_native_projection_starts_from_the_pretrained_rgb_one(tmp_path: Path) -> None:
    config = tiny_config(**{"finetune.init": "pretrained", "finetune.modalities": WITH_NATIVE})
    pretraining = _pretraining(tmp_path / "pre", config, ("rgb", "depth", "semseg"))
    net, _ = initial_net(config, pretrained=pretraining, init=None)
    stored = load_file(str(pretraining / ENCODER_FILE))
    weights = net.encoder.state_dict()
    torch.testing.assert_close(
        weights["input_adapters.native.proj.weight"][:, :3], stored["input_adapters.rgb.proj.weight"]
    )
    assert torch.count_nonzero(weights["input_adapters.native.proj.weight"][:, 3]) == 0
    torch.testing.assert_close(
        weights["input_adapters.native.proj.bias"], stored["input_adapters.rgb.proj.bias"]
    )


def test_a_tiny_model_trains_and_predicts_with_the_native_view(native_lake: Path, tmp_path: Path) -> None:
    config = tiny_config(**{"finetune.modalities": WITH_NATIVE, "finetune.epochs": 1})
    out = tmp_path / "native"
    model = train_deep(native_lake, split="default", out=out, config=config)
    assert isinstance(model, DeepModel)
    assert model.meta.extra["modalities"] == WITH_NATIVE
    assert model.net.encoder.state_dict()["input_adapters.native.proj.weight"].shape[1] == 4
    lake = Lake(native_lake)
    ids = lake.table("picks", columns=["pick_id"]).column(0).to_pylist()
    ids_a, scores_a = model.predict(lake, ids)
    loaded = load_model(out)
    ids_b, scores_b = loaded.predict(lake, ids)
    assert ids_a == ids_b and len(ids_a) > 0.9 * len(ids)
    np.testing.assert_allclose(scores_a, scores_b, rtol=1e-6)


def test_an_ablation_drops_the_native_view(native_lake: Path, tmp_path: Path) -> None:
    lake = copy_lake(native_lake, tmp_path / "lake", tables=(*COPIED, "splits", "crops"))
    base = tmp_path / "base.toml"
    base.write_text(
        '[deep]\nname = "native-plan"\ncheckpoint_every_s = 0.0\n'
        "[deep.encoder]\ndim = 32\ndepth = 1\nheads = 2\npatch_size = 8\nclass_embed_dim = 8\n"
        '[deep.finetune]\ninit = "random"\ncrop_size = 32\nimage_size = 32\npick_embed_dim = 16\n'
        f"head_hidden = 16\nepochs = 1\nbatch_size = 32\naugment = false\nmodalities = {WITH_NATIVE}\n"
    )
    plan_path = tmp_path / "plan.toml"
    plan_path.write_text(
        'split = "default"\nconfig = "base.toml"\n'
        '[[variants]]\nname = "default"\naxis = "reference"\n'
        '[[variants]]\nname = "no native view"\naxis = "native view"\n'
        'finetune.modalities = ["rgb", "depth", "pick_location"]\n'
    )
    plan = load_plan(plan_path)
    assert [v.config.finetune.modalities for v in plan.variants] == [
        tuple(WITH_NATIVE),
        tuple(WITH_NATIVE[:3]),
    ]
    result = run_plan(lake, plan, out=tmp_path / "out", n_replicates=20)
    assert "| native view | no native view |" in (tmp_path / "out" / "ablations.md").read_text()
    assert 0.0 <= result.rows()[1]["p"] <= 1.0
