"""Pretraining: decoder shapes, losses on hidden patches only, the loss falls, the encoder exports."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

pytest.importorskip("torch")

import torch

from pickeval.errors import ConfigError, ModelError
from pickeval.models.deep import EncoderConfig, load_multimae
from pickeval.models.deep.losses import depth_loss, patchify, rgb_loss, semseg_loss
from pickeval.models.deep.normalise import normalise_rgb, standardise_depth
from pickeval.models.deep.pretrain import MultiMAEPretrain, PretrainConfig, save_encoder
from tests.models.deep._official import official_decoder

if TYPE_CHECKING:
    from pathlib import Path

ENCODER = EncoderConfig(dim=32, depth=2, heads=2, image_size=32)
DECODER = PretrainConfig(decoder_dim=32, decoder_depth=1, decoder_heads=2)


def patterned_batch(size: int = 32, batch: int = 8) -> dict[str, torch.Tensor]:
    """Smooth images whose depth and classes follow the same layout as the colours."""
    yy, xx = torch.meshgrid(torch.arange(float(size)), torch.arange(float(size)), indexing="ij")
    rgb = torch.stack(
        [torch.stack([(xx / (3 + i)).sin(), (yy / (4 + i)).cos(), (xx + yy) / size]) for i in range(batch)]
    )
    depth = torch.stack([(500 + 10 * xx * (i % 3) + 5 * yy)[None] for i in range(batch)])
    quarter = slice(None, None, 4)
    labels = torch.stack(
        [
            ((xx[quarter, quarter] + i) > size / 8).long() + 2 * (yy[quarter, quarter] > size / 8).long()
            for i in range(batch)
        ]
    )
    return {"rgb": rgb, "depth": standardise_depth(depth), "semseg": labels}


def test_decoders_predict_every_modality_at_its_resolution() -> None:
    model = MultiMAEPretrain(ENCODER, DECODER)
    result = model.reconstruct(patterned_batch(64, 2), generator=torch.Generator().manual_seed(0))
    assert result.predictions["rgb"].shape == (2, 3, 64, 64)
    assert result.predictions["depth"].shape == (2, 1, 64, 64)
    assert result.predictions["semseg"].shape == (2, 10, 16, 16)  # class logits at 1/4
    assert result.plan.budget == 8  # a sixth of 3 x 16 tokens
    assert set(model.state_dict()) >= {
        "output_adapters.rgb.mask_token",
        "output_adapters.rgb.task_embeddings.depth",
        "output_adapters.semseg.decoder.kv.weight",
        "output_adapters.depth.decoder_transformer.0.attn.qkv.weight",
        "output_adapters.depth.proj_context.weight",
        "output_adapters.rgb.out_proj.weight",
    }


def test_losses_count_hidden_patches_only() -> None:
    """A prediction that is right on the hidden patches costs nothing, whatever it says elsewhere."""
    g = torch.Generator().manual_seed(0)
    rgb = torch.rand(2, 3, 32, 32, generator=g)
    hidden = torch.tensor([[True, False, False, True], [False, False, True, False]])
    target = patchify(rgb, 16)
    normed = (target - target.mean(-1, keepdim=True)) / torch.sqrt(target.var(-1, keepdim=True) + 1e-6)
    exact = normed.reshape(2, 2, 2, 16, 16, 3).permute(0, 5, 1, 3, 2, 4).reshape(2, 3, 32, 32)
    torch.testing.assert_close(patchify(exact, 16), normed)
    visible_pixels = (~hidden).float().reshape(2, 1, 2, 2).repeat_interleave(16, 2).repeat_interleave(16, 3)
    wrong_visible = exact + 5.0 * visible_pixels
    assert float(rgb_loss(wrong_visible, rgb, hidden, patch=16)) < 1e-8
    assert float(rgb_loss(exact + 1.0, rgb, hidden, patch=16)) == pytest.approx(1.0, rel=1e-4)

    depth = torch.randn(2, 1, 32, 32, generator=g)
    assert float(depth_loss(depth, depth, hidden, patch=16)) == 0.0
    assert float(depth_loss(depth + 0.5, depth, hidden, patch=16)) == pytest.approx(0.5)
    valid = torch.zeros_like(depth)
    valid[:, :, :16, :16] = 1.0  # only the first patch is valid: sample 1 has no valid hidden pixel
    off = depth.clone()
    off[:, :, 16:, :] += 3.0  # errors on invalid pixels only
    assert float(depth_loss(off, depth, hidden, patch=16, valid=valid)) == 0.0

    labels = torch.randint(0, 5, (2, 8, 8), generator=g)
    logits = torch.nn.functional.one_hot(labels, 5).permute(0, 3, 1, 2).float() * 50.0
    assert float(semseg_loss(logits, labels, hidden, patch=4)) < 1e-6
    assert float(semseg_loss(torch.zeros(2, 5, 8, 8), labels, hidden, patch=4)) == pytest.approx(
        float(torch.log(torch.tensor(5.0)))
    )
    nothing = torch.zeros_like(hidden)
    assert float(rgb_loss(exact + 1.0, rgb, nothing, patch=16)) == 0.0


def test_the_loss_goes_down_on_a_tiny_set() -> None:
    torch.manual_seed(0)
    model = MultiMAEPretrain(ENCODER, DECODER)
    batch = patterned_batch()
    optimiser = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=2e-3)

    def held_out() -> dict[str, float]:
        with torch.no_grad():
            _, parts = model(batch, generator=torch.Generator().manual_seed(123))
        return {m: float(v) for m, v in parts.items()}

    before = held_out()
    g = torch.Generator().manual_seed(1)
    for _ in range(25):
        loss, _ = model(batch, generator=g)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
    after = held_out()
    for m in before:
        assert after[m] < 0.8 * before[m], (m, before[m], after[m])
    assert model.adapter("rgb").pos_emb.grad is None  # the position embeddings stay fixed


def test_the_encoder_exports_in_the_official_layout(tmp_path: Path) -> None:
    model = MultiMAEPretrain(ENCODER, DECODER).eval()
    state = model.encoder_state_dict()
    assert not any(k.startswith("output_adapters.") for k in state)
    path = save_encoder(model, tmp_path / "encoder.safetensors")
    encoder = load_multimae(path, ENCODER).eval()
    whole = load_multimae(model.state_dict(), ENCODER)  # a pretraining checkpoint: decoders skipped
    assert any("decoder" in n for n in whole.load_notes)
    inputs = {k: v for k, v in patterned_batch(32, 2).items()}
    with torch.no_grad():
        assert torch.equal(encoder(inputs), model.encoder_only()(inputs))
        assert torch.equal(whole(inputs), encoder(inputs))


def test_masks_drawn_apart_give_the_same_loss() -> None:
    """A plan drawn outside the step (as a compiled step needs) equals drawing inside it."""
    model = MultiMAEPretrain(ENCODER, DECODER).eval()
    batch = patterned_batch(32, 3)
    with torch.no_grad():
        inside, _ = model(batch, generator=torch.Generator().manual_seed(9))
        plan = model.plan_masks(batch, generator=torch.Generator().manual_seed(9))
        apart, _ = model(batch, plan=plan)
    assert torch.equal(inside, apart)
    other = model.plan_masks(patterned_batch(64, 3), generator=torch.Generator().manual_seed(9))
    with pytest.raises(ModelError, match="mask plan"):
        model(batch, plan=other)
    with pytest.raises(ModelError, match="generator"):
        model(batch)


def test_the_semantic_decoder_runs_in_float32_under_autocast() -> None:
    model = MultiMAEPretrain(ENCODER, DECODER)
    with torch.autocast(device_type="cpu", dtype=torch.bfloat16):
        result = model.reconstruct(patterned_batch(32, 2), generator=torch.Generator().manual_seed(0))
        loss, _ = model(patterned_batch(32, 2), generator=torch.Generator().manual_seed(0))
    assert result.predictions["semseg"].dtype == torch.float32
    assert result.predictions["rgb"].dtype == torch.bfloat16
    loss.backward()
    assert torch.isfinite(loss)


def test_pretraining_refuses_the_pick_location() -> None:
    with pytest.raises(ConfigError, match="no targets for pick_location"):
        MultiMAEPretrain(EncoderConfig(dim=32, depth=1, heads=2, modalities=("rgb", "pick_location")))
    with pytest.raises(ConfigError, match="decoder_dim"):
        PretrainConfig(decoder_dim=30, decoder_heads=4)


def test_depth_standardisation_is_robust_and_skips_invalid_pixels() -> None:
    depth = torch.full((1, 10, 10), 1000.0)
    depth[0, :5] = 900.0
    depth[0, 0, 0] = 60000.0  # one wild value changes nothing: it is trimmed
    depth[0, 9, :] = 0.0  # invalid
    out = standardise_depth(depth)
    assert (out[0, 9] == 0).all()
    valid = depth[0] > 0
    values = depth[0][valid].sort().values
    middle = values[int(0.1 * len(values)) : int(0.9 * len(values))]
    expected = (depth[0] - middle.mean()) / torch.sqrt(middle.var() + 1e-6)
    torch.testing.assert_close(out[0][valid], expected[valid])
    assert float(standardise_depth(torch.zeros(1, 4, 4)).abs().sum()) == 0.0
    batch = torch.stack([depth, 2 * depth])
    torch.testing.assert_close(standardise_depth(batch)[0], out)
    rgb = normalise_rgb(torch.full((4, 4, 3), 255, dtype=torch.uint8))
    assert rgb.shape == (3, 4, 4)
    torch.testing.assert_close(rgb[0, 0, 0], torch.tensor((1 - 0.485) / 0.229))


def test_decoders_equal_the_official_spatial_output_adapter() -> None:
    model = MultiMAEPretrain(ENCODER, DECODER).eval()
    state = {k: v.detach() for k, v in model.state_dict().items()}
    with torch.no_grad():  # decoder weights off their initial zeros and ones (shared with the model)
        for key, value in state.items():
            if key.startswith("output_adapters.") and not key.endswith("pos_emb"):
                value.add_(0.05 * torch.randn_like(value))
    batch = patterned_batch(64, 3)
    with torch.no_grad():
        result = model.reconstruct(batch, generator=torch.Generator().manual_seed(4))
        plan = result.plan
        tokens = model.tokenize(batch)
        encoded = model.encode(plan.keep(torch.cat(list(tokens.values()), dim=1)))
    tasks = [(m, t.shape[1]) for m, t in tokens.items()]
    for m, prediction in result.predictions.items():
        expected = official_decoder(
            state,
            f"output_adapters.{m}.",
            encoded,
            ids_keep=plan.ids_keep,
            ids_restore=plan.ids_restore,
            tasks=tasks,
            own=m,
            grid=(4, 4),
            heads=2,
            channels=prediction.shape[1],
        )
        torch.testing.assert_close(prediction, expected, rtol=1e-5, atol=1e-5)
