"""The multimodal ViT encoder of MultiMAE (`MultiViT`): its config and its forward pass.

Token order and parameter names are the official ``MultiViT``'s (EPFL-VILAB/MultiMAE): the modality
tokens in the order of the input dict's keys (each modality row-major over its patch grid), then the
``num_global_tokens`` global tokens; no final norm. State dict keys::

    global_tokens                        (1, G, dim)
    input_adapters.<modality>.pos_emb    (1, dim, grid, grid)   fixed sin-cos, not trained
    input_adapters.<modality>.proj.*     Conv2d(channels, dim, patch, patch)
    input_adapters.semseg.class_emb.weight   (classes, class_embed_dim)
    encoder.<i>.{norm1, attn.qkv, attn.proj, norm2, mlp.fc1, mlp.fc2}.{weight, bias}

so an official checkpoint (its ``'model'`` dict) loads with `pickeval.models.deep.weights.load_multimae`
and yields the same tokens.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Literal, get_args

import torch
from torch import nn

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError, ModelError
from pickeval.models.deep.adapters import PatchInputAdapter, SemSegInputAdapter
from pickeval.models.deep.blocks import Block, init_weights
from pickeval.schemas.classes import SEMANTIC_CLASSES

if TYPE_CHECKING:
    from collections.abc import Mapping

Modality = Literal["rgb", "depth", "semseg", "pick_location", "native"]
MODALITIES: tuple[Modality, ...] = get_args(Modality)
IMAGE_CHANNELS: dict[str, int] = {"rgb": 3, "depth": 1, "pick_location": 1, "native": 4}
"""Channels of the float image modalities; ``semseg`` is an integer class map. ``native`` is the
camera's own RGB at the pick (not resampled) and a fourth channel saying which pixels lie inside the
image (1) or are the border's padding (0)."""
SEMSEG_CLASSES = len(SEMANTIC_CLASSES) + 1
"""Labels of the lake's semantic maps: 0 background or unknown, ``i + 1`` for class ``i``."""


@dataclass(frozen=True)
class EncoderConfig:
    """Shape of a `MultiViT`. ``dim=768, depth=12, heads=12`` at 224 px is MultiMAE-B (ViT-B/16)."""

    dim: Annotated[int, Range(4, 8192)]
    depth: Annotated[int, Range(1, 256)]
    heads: Annotated[int, Range(1, 256)]
    patch_size: Annotated[int, Range(1, 512)] = 16
    image_size: Annotated[int, Range(1, 8192)] = 224  # the grid the stored pos_emb is built for
    modalities: tuple[Modality, ...] = ("rgb", "depth", "semseg")
    semseg_classes: Annotated[int, Range(2, 65536)] = SEMSEG_CLASSES
    semseg_stride: Annotated[int, Range(1, 64)] = 4  # class maps come at 1/4 of the image resolution
    class_embed_dim: Annotated[int, Range(1, 4096)] = 64
    num_global_tokens: Annotated[int, Range(0, 64)] = 1
    mlp_ratio: Annotated[float, Range(0, 64, min_open=True)] = 4.0
    drop_path_rate: Annotated[float, Range(0, 1, max_open=True)] = 0.0  # stochastic depth, last block

    def __post_init__(self) -> None:
        check_fields(self)
        if self.dim % 4:
            msg = f"EncoderConfig.dim: {self.dim} is not divisible by 4 (the 2-D sin-cos position embedding)"
            raise ConfigError(msg)
        if self.dim % self.heads:
            msg = f"EncoderConfig.heads: {self.heads} does not divide dim {self.dim}"
            raise ConfigError(msg)
        if self.image_size % self.patch_size:
            msg = (
                f"EncoderConfig.image_size: {self.image_size} is not a multiple of "
                f"patch_size {self.patch_size}"
            )
            raise ConfigError(msg)
        if not self.modalities or len(set(self.modalities)) != len(self.modalities):
            msg = (
                f"EncoderConfig.modalities: {list(self.modalities)} must list distinct modalities "
                f"of {list(MODALITIES)}"
            )
            raise ConfigError(msg)
        if "semseg" in self.modalities and self.patch_size % self.semseg_stride:
            msg = (
                f"EncoderConfig.semseg_stride: {self.semseg_stride} does not divide patch_size "
                f"{self.patch_size}; a class-map patch must be a whole number of labels"
            )
            raise ConfigError(msg)

    @classmethod
    def vit_base(cls, **overrides: object) -> EncoderConfig:
        """MultiMAE-B: ViT-B/16 at 224 px (768 wide, 12 blocks, 12 heads)."""
        fields: dict[str, object] = {"dim": 768, "depth": 12, "heads": 12} | overrides
        return cls(**fields)  # type: ignore[arg-type]

    def tokens_per_modality(self, image_size: int | None = None) -> int:
        """Patch tokens of one modality for a square input of ``image_size`` px (default: the config's)."""
        side = (image_size or self.image_size) // self.patch_size
        return side * side


def _adapter(modality: str, config: EncoderConfig) -> PatchInputAdapter | SemSegInputAdapter:
    if modality == "semseg":
        return SemSegInputAdapter(
            config.semseg_classes,
            config.dim,
            patch_size=config.patch_size,
            image_size=config.image_size,
            stride=config.semseg_stride,
            class_dim=config.class_embed_dim,
        )
    return PatchInputAdapter(
        IMAGE_CHANNELS[modality], config.dim, patch_size=config.patch_size, image_size=config.image_size
    )


class MultiViT(nn.Module):
    """MultiMAE's encoder without masking.

    ``forward({modality: tensor})`` -> ``(B, N_tokens + num_global_tokens, dim)``: rgb, depth and
    pick_location as ``(B, C, H, W)`` floats, semseg as a ``(B, H/stride, W/stride)`` long class map.
    Keys without an adapter are skipped, as the official forward does.
    """

    def __init__(self, config: EncoderConfig) -> None:
        super().__init__()
        self.config = config
        self.input_adapters = nn.ModuleDict({m: _adapter(m, config) for m in config.modalities})
        self.global_tokens = nn.Parameter(torch.zeros(1, config.num_global_tokens, config.dim))
        nn.init.trunc_normal_(self.global_tokens, std=0.02, a=-2.0, b=2.0)
        rates = torch.linspace(0, config.drop_path_rate, config.depth, device="cpu").tolist()
        self.encoder = nn.Sequential(
            *(
                Block(config.dim, config.heads, mlp_ratio=config.mlp_ratio, drop_path_rate=rate)
                for rate in rates
            )
        )
        init_weights(self)
        self.load_notes: tuple[str, ...] = ()  # what `load_multimae` skipped or adapted, for the log

    @property
    def num_global_tokens(self) -> int:
        return self.config.num_global_tokens

    def adapter(self, modality: str) -> PatchInputAdapter | SemSegInputAdapter:
        """The input adapter of ``modality`` (KeyError when the encoder has none)."""
        adapter = self.input_adapters[modality]
        assert isinstance(adapter, PatchInputAdapter | SemSegInputAdapter)
        return adapter

    def known(self, inputs: Mapping[str, torch.Tensor]) -> list[str]:
        """The keys of ``inputs`` this encoder has adapters for, in the inputs' order."""
        names = [m for m in inputs if m in self.input_adapters]
        if not names:
            msg = (
                f"none of the inputs {list(inputs)} is a modality of this encoder "
                f"({', '.join(self.config.modalities)})"
            )
            raise ModelError(msg)
        return names

    def token_counts(self, inputs: Mapping[str, torch.Tensor]) -> dict[str, int]:
        """Patch tokens per modality of ``inputs`` (in token order), from the shapes alone; the global
        tokens follow them."""
        counts: dict[str, int] = {}
        for name in self.known(inputs):
            rows, cols = self.adapter(name).grid(*inputs[name].shape[-2:])
            counts[name] = rows * cols
        return counts

    def tokenize(self, inputs: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Per modality ``(B, n, dim)`` patch tokens with position embeddings, before the transformer."""
        return {name: self.adapter(name)(inputs[name]) for name in self.known(inputs)}

    def encode(self, tokens: torch.Tensor) -> torch.Tensor:
        """Append the global tokens to ``(B, n, dim)`` patch tokens and run the transformer."""
        glob = self.global_tokens.expand(tokens.shape[0], -1, -1)
        out: torch.Tensor = self.encoder(torch.cat([tokens, glob], dim=1))
        return out

    def forward(self, inputs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        return self.encode(torch.cat(list(self.tokenize(inputs).values()), dim=1))

    def encoder_state_dict(self) -> dict[str, torch.Tensor]:
        """The encoder's weights in the official MultiViT layout (no decoders), detached on the CPU."""
        return {
            k: v.detach().cpu().contiguous()
            for k, v in self.state_dict().items()
            if not k.startswith("output_adapters.")
        }
