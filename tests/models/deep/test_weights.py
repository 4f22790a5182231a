"""Loading weights: an official-layout state dict loads strictly and gives the official tokens."""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

import torch
import torch.nn.functional as F
from safetensors.torch import save_file

from pickeval.errors import ConfigError, ModelError
from pickeval.models.deep import EncoderConfig, Modality, MultiViT, load_multimae
from tests.models.deep._official import official_state_dict, official_tokens
from tests.models.deep.test_encoder import inputs_for

if TYPE_CHECKING:
    from pathlib import Path

RDS: tuple[Modality, ...] = ("rgb", "depth", "semseg")
CONFIG = EncoderConfig(dim=32, depth=2, heads=4, image_size=64, modalities=RDS)


def official() -> dict[str, torch.Tensor]:
    return official_state_dict(dim=32, depth=2, modalities=RDS, image_size=64)


def test_official_layout_loads_with_no_missing_or_unexpected_keys() -> None:
    state = official()
    encoder = load_multimae(state, CONFIG)
    assert set(encoder.state_dict()) == set(state)
    assert encoder.load_notes == ()
    for key, value in state.items():
        assert torch.equal(encoder.state_dict()[key], value), key


@pytest.mark.parametrize("size", [64, 96, 32])
def test_tokens_equal_the_official_forward(size: int) -> None:
    """At the stored grid and at other crop sizes (interpolated position embeddings)."""
    state = official()
    encoder = load_multimae(state, CONFIG).eval()
    inputs = inputs_for(RDS, size, batch=3)
    with torch.no_grad():
        ours = encoder(inputs)
    torch.testing.assert_close(ours, official_tokens(state, inputs, heads=4), rtol=1e-5, atol=1e-5)
    with torch.no_grad():  # token order follows the inputs' keys
        flipped = {m: inputs[m] for m in ("semseg", "rgb")}
        torch.testing.assert_close(
            encoder(flipped), official_tokens(state, flipped, heads=4), rtol=1e-5, atol=1e-5
        )


@pytest.mark.parametrize("suffix", [".safetensors", ".pth"])
def test_save_then_load_gives_identical_tokens(tmp_path: Path, suffix: str) -> None:
    encoder = MultiViT(CONFIG).eval()
    path = tmp_path / f"encoder{suffix}"
    if suffix == ".safetensors":
        save_file(encoder.encoder_state_dict(), str(path))
    else:  # the official checkpoints' layout: the weights under 'model'
        torch.save({"model": encoder.encoder_state_dict()}, path)
    loaded = load_multimae(path, CONFIG).eval()
    inputs = inputs_for(RDS, 64)
    with torch.no_grad():
        assert torch.equal(encoder(inputs), loaded(inputs))


def test_decoder_keys_and_unused_adapters_are_skipped_with_a_note() -> None:
    state = official() | {"output_adapters.rgb.mask_token": torch.zeros(1, 1, 8)}
    encoder = load_multimae(
        state, EncoderConfig(dim=32, depth=2, heads=4, image_size=64, modalities=("rgb",))
    )
    notes = " ".join(encoder.load_notes)
    assert "1 decoder" in notes
    assert "depth, semseg" in notes
    assert list(encoder.input_adapters) == ["rgb"]


def test_a_modality_absent_from_the_checkpoint_is_refused_unless_fresh() -> None:
    config = EncoderConfig(
        dim=32, depth=2, heads=4, image_size=64, modalities=("rgb", "depth", "pick_location")
    )
    with pytest.raises(ModelError, match="no input adapter for pick_location"):
        load_multimae(official(), config)
    encoder = load_multimae(official(), config, fresh_modalities=("pick_location",))
    assert "pick_location" in " ".join(encoder.load_notes)
    assert encoder(inputs_for(("rgb", "depth", "pick_location"), 64)).shape == (2, 3 * 16 + 1, 32)
    with pytest.raises(ConfigError, match="fresh_modalities"):
        load_multimae(official(), config, fresh_modalities=("semseg",))


def test_another_grid_of_position_embeddings_is_interpolated_as_the_official_finetuning() -> None:
    """A 224-px checkpoint loaded for 96-px crops: its 14 x 14 embeddings become 6 x 6 (bicubic)."""
    state = official_state_dict(dim=32, depth=2, modalities=RDS, image_size=224)
    config = EncoderConfig(dim=32, depth=2, heads=4, image_size=96, modalities=RDS)
    encoder = load_multimae(state, config).eval()
    assert encoder.adapter("rgb").pos_emb.shape == (1, 32, 6, 6)
    assert any("from 14 x 14 to 6 x 6" in n for n in encoder.load_notes)
    assert set(encoder.state_dict()) == set(state)
    finetuned = {
        k: F.interpolate(v, size=(6, 6), mode="bicubic", align_corners=False) if k.endswith("pos_emb") else v
        for k, v in state.items()
    }
    inputs = inputs_for(RDS, 96)
    with torch.no_grad():
        torch.testing.assert_close(
            encoder(inputs), official_tokens(finetuned, inputs, heads=4), rtol=1e-5, atol=1e-5
        )
    # the encoder's own state dict now fits a fresh encoder of the same config
    load_multimae(encoder.encoder_state_dict(), config)


def test_mismatches_are_listed() -> None:
    state = official()
    state.pop("encoder.1.mlp.fc2.bias")
    state["norm.weight"] = torch.ones(32)
    state["encoder.0.attn.qkv.weight"] = torch.zeros(48, 32)
    with pytest.raises(ModelError) as info:
        load_multimae(state, CONFIG)
    text = str(info.value)
    assert "missing keys: encoder.1.mlp.fc2.bias" in text
    assert "unexpected keys: norm.weight" in text
    assert "encoder.0.attn.qkv.weight (48, 32) vs (96, 32)" in text
    deeper = EncoderConfig(dim=32, depth=3, heads=4, image_size=64, modalities=RDS)
    with pytest.raises(ModelError, match=r"missing keys: encoder\.2"):
        load_multimae(official(), deeper)


def test_files_that_are_not_plain_tensors_are_refused(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="no such weights file"):
        load_multimae(tmp_path / "absent.pth", CONFIG)
    objects = tmp_path / "with-args.pth"
    torch.save({"model": official(), "args": argparse.Namespace(lr=1.0)}, objects)
    with pytest.raises(ModelError, match="cannot be read as tensors only"):
        load_multimae(objects, CONFIG)
    scalars = tmp_path / "scalars.pth"
    torch.save({"model": official() | {"epoch": 3}}, scalars)
    with pytest.raises(ModelError, match="not tensors"):
        load_multimae(scalars, CONFIG)
    broken = tmp_path / "broken.safetensors"
    broken.write_bytes(b"not a safetensors file")
    with pytest.raises(ModelError, match="not a readable safetensors"):
        load_multimae(broken, CONFIG)
