"""Finetuning: the network learns, a frozen encoder stays put, checkpoints round-trip and are checked,
modalities the pretraining lacks are refused, and a stopped run resumes to the same end state."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

import numpy as np
import torch
import torch.nn.functional as F
from safetensors.torch import load_file, save_file

from pickeval.errors import ConfigError, ModelError
from pickeval.lake import Lake
from pickeval.models import load_model
from pickeval.models.checkpoint import CheckpointMeta, read_checkpoint, write_checkpoint
from pickeval.models.deep.encoder import MultiViT
from pickeval.models.deep.finetune import ENCODER_FILE, PRETRAIN_KIND, TrainingStopped, initial_net
from pickeval.models.deep.model import WEIGHTS_FILE, DeepModel, build_net
from pickeval.models.deep.net import encoder_config
from pickeval.models.deep.train import train_deep
from pickeval.models.training_picks import TRAINING_PICKS_FILE
from tests.models.deep.conftest import tiny_config

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.models.deep.config import DeepConfig


def synthetic_batch(
    config: DeepConfig, n: int = 16, seed: int = 0
) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    size = config.finetune.image_size
    images = {
        m: torch.randn(n, 3 if m == "rgb" else 1, size, size, generator=g) for m in config.finetune.modalities
    }
    first = build_net(config).pick_embed[0]
    assert isinstance(first, torch.nn.Linear)
    features = torch.randn(n, first.in_features, generator=g)
    return images, features


@pytest.mark.parametrize("pooling", ["cross_attention", "mean"])
def test_the_loss_goes_down_on_a_tiny_set(pooling: str) -> None:
    config = tiny_config(**{"finetune.pooling": pooling, "finetune.attention_heads": 2})
    torch.manual_seed(0)
    net = build_net(config)
    images, features = synthetic_batch(config)
    labels = (features[:, 0] > 0).float()  # learnable from the pick features alone
    optimizer = torch.optim.AdamW(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(40):
        loss = F.binary_cross_entropy_with_logits(net(images, features), labels)
        optimizer.zero_grad()
        loss.backward()  # type: ignore[no-untyped-call]
        optimizer.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]


def test_a_frozen_encoder_receives_no_gradient() -> None:
    net = build_net(tiny_config(**{"finetune.encoder": "frozen"}))
    net.train()
    assert not net.encoder.training  # stays in eval mode
    images, features = synthetic_batch(tiny_config())
    net(images, features).sum().backward()
    assert all(p.grad is None for p in net.encoder.parameters())
    assert all(p.grad is not None for p in net.head.parameters())


def test_save_load_gives_identical_predictions(crops_lake: Path, tiny_checkpoint: Path) -> None:
    lake = Lake(crops_lake)
    ids = lake.table("picks", columns=["pick_id"]).column(0).to_pylist()
    first = DeepModel.load(tiny_checkpoint)
    ids_a, scores_a = first.predict(lake, ids)
    second = load_model(tiny_checkpoint)
    assert isinstance(second, DeepModel) and second.info.kind == "deep"
    ids_b, scores_b = second.predict(lake, list(reversed(ids)))
    by_id = dict(zip(ids_b, scores_b, strict=True))
    assert len(ids_a) > 0.9 * len(ids)  # picks without crops are the only ones left out
    np.testing.assert_array_equal(scores_a, [by_id[p] for p in ids_a])
    assert ((scores_a > 0) & (scores_a < 1)).all()
    meta = read_checkpoint(tiny_checkpoint)
    assert meta.kind == "deep" and meta.crop_set_version is not None
    assert set(meta.validation) >= {"auc", "log_loss", "n"}
    assert meta.extra["modalities"] == ["rgb", "depth", "pick_location"]


def _rewrite(
    source: Path, out: Path, *, state: dict[str, torch.Tensor] | None = None, **fields: object
) -> Path:
    """A copy of checkpoint ``source`` with other weights or fields, hashed anew (a checkpoint some
    other pickeval wrote, not a tampered one)."""
    meta = read_checkpoint(source)
    out.mkdir()
    save_file(state if state is not None else load_file(str(source / WEIGHTS_FILE)), str(out / WEIGHTS_FILE))
    write_checkpoint(out, CheckpointMeta(**{**meta.__dict__, **fields, "content_hash": ""}), [WEIGHTS_FILE])
    return out


def test_a_checkpoint_of_another_version_or_shape_is_refused(tiny_checkpoint: Path, tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="crop set v99"):
        DeepModel.load(_rewrite(tiny_checkpoint, tmp_path / "crops", crop_set_version=99))
    with pytest.raises(ModelError, match="feature set v0"):
        DeepModel.load(_rewrite(tiny_checkpoint, tmp_path / "features", feature_set_version=0))
    state = load_file(str(tiny_checkpoint / WEIGHTS_FILE))
    state["head.0.weight"] = torch.zeros(3, 3)
    with pytest.raises(ModelError, match=r"do not fit.*head\.0\.weight \(3, 3\)"):
        DeepModel.load(_rewrite(tiny_checkpoint, tmp_path / "shape", state=state))
    json_path = tiny_checkpoint / "pickeval-model.json"
    tampered = tmp_path / "tampered"
    tampered.mkdir()
    for name in (WEIGHTS_FILE, TRAINING_PICKS_FILE):
        (tampered / name).write_bytes((tiny_checkpoint / name).read_bytes())
    body = json.loads(json_path.read_text())
    body["extra"]["pos_weight"] = 1.0
    (tampered / "pickeval-model.json").write_text(json.dumps(body))
    with pytest.raises(ModelError, match="content hash"):
        DeepModel.load(tampered)


def _pretraining(folder: Path, config: DeepConfig, modalities: tuple[str, ...]) -> Path:
    encoder = MultiViT(encoder_config(config, modalities, config.pretrain.image_size))
    folder.mkdir()
    save_file(encoder.encoder_state_dict(), str(folder / ENCODER_FILE))
    meta = CheckpointMeta(
        kind=PRETRAIN_KIND,
        name="pre",
        config_toml="",
        feature_set_version=None,
        crop_set_version=None,
        split="default",
        training_sources=(),
        validation={},
        extra={"modalities": list(modalities), "encoder": json.loads(json.dumps(config.encoder.__dict__))},
    )
    write_checkpoint(folder, meta, [ENCODER_FILE])
    return folder


def test_a_modality_absent_from_pretraining_is_refused(tmp_path: Path) -> None:
    config = tiny_config(**{"finetune.init": "pretrained"})
    rgb_only = _pretraining(tmp_path / "rgb", config, ("rgb",))
    with pytest.raises(ModelError, match="finetuning on depth, which the pretraining did not see"):
        initial_net(config, pretrained=rgb_only, init=None)
    # RGB and the pick-location image (never pretrained: it starts fresh) are fine.
    fine = tiny_config(**{"finetune.init": "pretrained", "finetune.modalities": ["rgb", "pick_location"]})
    net, label = initial_net(fine, pretrained=rgb_only, init=None)
    stored = load_file(str(rgb_only / ENCODER_FILE))
    torch.testing.assert_close(
        net.encoder.state_dict()["encoder.0.attn.qkv.weight"], stored["encoder.0.attn.qkv.weight"]
    )
    assert label.startswith("in-domain")
    with pytest.raises(ConfigError, match="needs --pretrained"):
        initial_net(config, pretrained=None, init=None)


def test_crops_missing_from_the_lake_are_refused(crops_lake: Path, tmp_path: Path) -> None:
    config = tiny_config(**{"finetune.crop_size": 48, "finetune.image_size": 48})
    with pytest.raises(ModelError, match=r"holds no local crops of 48 px.*crop_size = 48"):
        train_deep(crops_lake, split="default", out=tmp_path / "m", config=config)


def test_a_stopped_run_resumes_to_the_same_end_state(
    crops_lake: Path, tiny_checkpoint: Path, tmp_path: Path
) -> None:
    out = tmp_path / "resumed"
    with pytest.raises(TrainingStopped):
        train_deep(crops_lake, split="default", out=out, config=tiny_config(), stop_after_steps=3)
    assert not out.exists() and (tmp_path / "resumed.partial" / "state.json").is_file()
    train_deep(crops_lake, split="default", out=out, config=tiny_config())
    assert not (tmp_path / "resumed.partial").exists()
    resumed, straight = load_file(str(out / WEIGHTS_FILE)), load_file(str(tiny_checkpoint / WEIGHTS_FILE))
    assert resumed.keys() == straight.keys()
    for key, value in straight.items():
        assert torch.equal(resumed[key], value), key
    assert read_checkpoint(out).validation == read_checkpoint(tiny_checkpoint).validation


def test_auto_stage_pretrains_in_domain_then_finetunes_from_it(crops_lake: Path, tmp_path: Path) -> None:
    config = tiny_config(
        **{
            "finetune.init": "pretrained",
            "finetune.epochs": 1,
            "finetune.augment": False,
            "pretrain.steps": 2,
        }
    )
    model = train_deep(crops_lake, split="default", out=tmp_path / "deep", config=config)
    assert isinstance(model, DeepModel)
    pretraining = read_checkpoint(tmp_path / "deep.pretrain")
    assert pretraining.kind == PRETRAIN_KIND and pretraining.extra["steps"] == 2
    assert pretraining.extra["modalities"] == ["rgb", "depth", "semseg"]
    assert model.meta.extra["init"] == f"in-domain pretraining {pretraining.content_hash[:12]}"
    # The finetuned encoder started from the pretrained one (the blocks moved, but from there).
    stored = load_file(str(tmp_path / "deep.pretrain" / ENCODER_FILE))
    assert stored.keys() >= {
        k.removeprefix("encoder.") for k in model.net.state_dict() if k.startswith("encoder.encoder.")
    }
