"""The encoder: shapes for every modality subset and crop size, official token order and values."""

from __future__ import annotations

import itertools

import pytest

pytest.importorskip("torch")

import torch

from pickeval.errors import ConfigError, ModelError
from pickeval.models.deep import IMAGE_CHANNELS, MODALITIES, EncoderConfig, Modality, MultiViT
from pickeval.models.deep.adapters import SemSegInputAdapter
from tests.models.deep._official import official_sincos

TINY = {"dim": 16, "depth": 1, "heads": 2, "image_size": 64}


def inputs_for(
    modalities: tuple[str, ...], size: int, *, batch: int = 2, seed: int = 0
) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    out: dict[str, torch.Tensor] = {}
    for m in modalities:
        if m == "semseg":
            out[m] = torch.randint(0, 10, (batch, size // 4, size // 4), generator=g)
        else:
            out[m] = torch.randn(batch, IMAGE_CHANNELS[m], size, size, generator=g)
    return out


SUBSETS: list[tuple[Modality, ...]] = [s for r in range(1, 5) for s in itertools.combinations(MODALITIES, r)]


@pytest.mark.parametrize("modalities", SUBSETS, ids=["-".join(s) for s in SUBSETS])
def test_every_modality_subset_gives_its_tokens_then_the_global_token(
    modalities: tuple[Modality, ...],
) -> None:
    encoder = MultiViT(EncoderConfig(**TINY, modalities=modalities)).eval()
    for size in (32, 96, 144):  # the stored grid is 4 x 4: smaller and larger inputs interpolate it
        inputs = inputs_for(modalities, size)
        tokens = encoder(inputs)
        per = (size // 16) ** 2
        assert encoder.token_counts(inputs) == dict.fromkeys(modalities, per)
        assert tokens.shape == (2, per * len(modalities) + 1, 16)
        assert torch.isfinite(tokens).all()


def test_token_order_follows_the_input_keys() -> None:
    """Attention does not see sequence order: swapping the inputs swaps the token blocks exactly."""
    encoder = MultiViT(EncoderConfig(**TINY, modalities=("rgb", "depth"))).eval()
    inputs = inputs_for(("rgb", "depth"), 64)
    with torch.no_grad():
        forward = encoder(inputs)
        backward = encoder({"depth": inputs["depth"], "rgb": inputs["rgb"]})
    n = 16
    torch.testing.assert_close(forward[:, :n], backward[:, n : 2 * n])
    torch.testing.assert_close(forward[:, n : 2 * n], backward[:, :n])
    torch.testing.assert_close(forward[:, -1], backward[:, -1])


def test_unknown_inputs_are_skipped_like_the_official_forward() -> None:
    encoder = MultiViT(EncoderConfig(**TINY, modalities=("rgb",)))
    inputs = inputs_for(("rgb", "depth"), 32)
    assert encoder(inputs).shape == (2, 4 + 1, 16)
    with pytest.raises(ModelError, match="none of the inputs"):
        encoder({"depth": inputs["depth"]})


def test_global_tokens_come_last_and_can_be_several() -> None:
    encoder = MultiViT(EncoderConfig(**TINY, modalities=("rgb",), num_global_tokens=3)).eval()
    inputs = inputs_for(("rgb",), 32)
    with torch.no_grad():
        # With zeroed blocks the transformer is the identity: the output is the input sequence itself.
        for p in encoder.encoder.parameters():
            p.zero_()
        tokens = encoder(inputs)
    torch.testing.assert_close(tokens[:, -3:], encoder.global_tokens.expand(2, -1, -1))
    torch.testing.assert_close(tokens[:, :4], encoder.tokenize(inputs)["rgb"])


def test_stored_position_embedding_is_the_official_fixed_sincos() -> None:
    encoder = MultiViT(EncoderConfig(dim=32, depth=1, heads=2, image_size=224))
    pos = encoder.adapter("rgb").pos_emb
    assert pos.shape == (1, 32, 14, 14)
    assert not pos.requires_grad
    torch.testing.assert_close(pos, official_sincos(14, 32), rtol=0, atol=0)
    semseg = encoder.adapter("semseg")
    assert isinstance(semseg, SemSegInputAdapter)
    assert semseg.pos_emb.shape == (1, 32, 14, 14)
    assert semseg.class_emb.weight.shape == (10, 64)
    assert semseg.proj.weight.shape == (32, 64, 4, 4)


def test_parameter_names_are_the_official_ones() -> None:
    encoder = MultiViT(EncoderConfig(**TINY, modalities=("rgb", "semseg")))
    names = set(encoder.state_dict())
    for key in (
        "global_tokens",
        "input_adapters.rgb.pos_emb",
        "input_adapters.rgb.proj.weight",
        "input_adapters.semseg.class_emb.weight",
        "encoder.0.norm1.weight",
        "encoder.0.attn.qkv.weight",
        "encoder.0.attn.qkv.bias",
        "encoder.0.attn.proj.weight",
        "encoder.0.norm2.bias",
        "encoder.0.mlp.fc1.weight",
        "encoder.0.mlp.fc2.bias",
    ):
        assert key in names
    assert not any(k.startswith("norm.") for k in names)  # MultiViT has no final norm


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"dim": 18, "heads": 2}, "divisible by 4"),
        ({"dim": 16, "heads": 3}, "does not divide"),
        ({"image_size": 60}, "multiple of patch_size"),
        ({"modalities": ()}, "distinct"),
        ({"modalities": ("rgb", "rgb")}, "distinct"),
        ({"modalities": ("thermal",)}, "modalities"),
        ({"semseg_stride": 3}, "semseg_stride"),
        ({"depth": 0}, "depth"),
    ],
)
def test_config_refuses_bad_shapes(fields: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        EncoderConfig(**(TINY | fields))  # type: ignore[arg-type]


def test_image_sizes_off_the_patch_grid_are_refused() -> None:
    encoder = MultiViT(EncoderConfig(**TINY, modalities=("rgb",)))
    with pytest.raises(ModelError, match="multiple of the 16-px patches"):
        encoder({"rgb": torch.zeros(1, 3, 40, 48)})
