"""In-domain MultiMAE pretraining: the encoder, the masking, one decoder per modality, the losses.

`MultiMAEPretrain` is the official ``MultiMAE`` module: a `MultiViT` plus ``output_adapters``, so its
state dict has the official pretraining layout (``input_adapters``, ``encoder``, ``global_tokens``,
``output_adapters``) and `encoder_state_dict` the official MultiViT one. One step::

    loss, parts = model(batch, generator=generator)   # parts: {"rgb": ..., "depth": ..., "semseg": ...}
    loss.backward()

``batch`` holds ``rgb`` ``(B, 3, H, W)`` (`normalise_rgb`), ``depth`` ``(B, 1, H, W)`` (standardised,
`standardise_depth`) with an optional ``depth_valid`` mask, and ``semseg`` ``(B, H/4, W/4)`` long, as
`pickeval.models.deep.scenes` yields them. The targets are the inputs themselves; the losses are taken on
the patches hidden from the encoder and summed without weights, as the official default.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Literal

import torch
from torch import nn

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError, ModelError
from pickeval.models.deep.blocks import init_weights
from pickeval.models.deep.decoders import SpatialDecoder
from pickeval.models.deep.encoder import IMAGE_CHANNELS, EncoderConfig, MultiViT
from pickeval.models.deep.losses import depth_loss, rgb_loss, semseg_loss
from pickeval.models.deep.masking import VISIBLE_SHARE, MaskPlan, sample_masks, visible_budget

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

PRETRAIN_MODALITIES = ("rgb", "depth", "semseg")
"""What a scene has a target for; the pick-location image exists only for a pick (finetuning)."""


@dataclass(frozen=True)
class PretrainConfig:
    """Decoders and masking of the pretraining (MultiMAE's defaults)."""

    decoder_dim: Annotated[int, Range(4, 4096)] = 256
    decoder_depth: Annotated[int, Range(0, 32)] = 2
    decoder_heads: Annotated[int, Range(1, 64)] = 8
    visible_share: Annotated[float, Range(0, 1, min_open=True)] = VISIBLE_SHARE
    visible_tokens: Annotated[int, Range(1, 1_000_000)] | None = None  # a fixed count instead of the share
    alpha: Annotated[float, Range(0, 1000, min_open=True)] = 1.0  # symmetric Dirichlet concentration
    # decoders run outside autocast, as the official semantic adapter
    fp32_decoders: tuple[Literal["rgb", "depth", "semseg"], ...] = ("semseg",)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.decoder_dim % 4 or self.decoder_dim % self.decoder_heads:
            msg = (
                f"PretrainConfig.decoder_dim: {self.decoder_dim} must be divisible by 4 and by "
                f"decoder_heads {self.decoder_heads}"
            )
            raise ConfigError(msg)

    def budget(self, total_tokens: int) -> int:
        if self.visible_tokens is not None:
            if self.visible_tokens > total_tokens:
                msg = (
                    f"PretrainConfig.visible_tokens: {self.visible_tokens} exceeds the {total_tokens} tokens"
                )
                raise ConfigError(msg)
            return self.visible_tokens
        return visible_budget(total_tokens, share=self.visible_share)


@dataclass(frozen=True)
class Reconstruction:
    """What the decoders made of one batch: predictions per modality and the masks used."""

    predictions: dict[str, torch.Tensor]
    plan: MaskPlan


class MultiMAEPretrain(MultiViT):
    """A `MultiViT` with a `SpatialDecoder` per modality, trained by masked reconstruction."""

    def __init__(self, encoder_config: EncoderConfig, config: PretrainConfig | None = None) -> None:
        others = [m for m in encoder_config.modalities if m not in PRETRAIN_MODALITIES]
        if others:
            msg = (
                f"pretraining has no targets for {', '.join(others)}; pretrain on "
                f"{', '.join(PRETRAIN_MODALITIES)} and add it when finetuning"
            )
            raise ConfigError(msg)
        super().__init__(encoder_config)
        self.pretrain_config = config = config or PretrainConfig()
        enc = encoder_config
        self.output_adapters = nn.ModuleDict(
            {
                m: SpatialDecoder(
                    m,
                    enc.semseg_classes if m == "semseg" else IMAGE_CHANNELS[m],
                    encoder_dim=enc.dim,
                    context_modalities=enc.modalities,
                    dim=config.decoder_dim,
                    depth=config.decoder_depth,
                    heads=config.decoder_heads,
                    patch_size=enc.patch_size,
                    stride=enc.semseg_stride if m == "semseg" else 1,
                    image_size=enc.image_size,
                    mlp_ratio=enc.mlp_ratio,
                )
                for m in enc.modalities
            }
        )
        init_weights(self.output_adapters)

    def _inputs(self, batch: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        inputs: dict[str, torch.Tensor] = {m: batch[m] for m in self.config.modalities if m in batch}
        if not inputs:
            msg = f"the batch has none of the modalities {', '.join(self.config.modalities)}"
            raise ModelError(msg)
        return inputs

    def plan_masks(self, batch: Mapping[str, torch.Tensor], *, generator: torch.Generator) -> MaskPlan:
        """The masks of one batch, from its shapes alone: draw them outside a compiled step (the draw
        loops in Python) and pass them as ``plan``."""
        inputs = self._inputs(batch)
        counts = self.token_counts(inputs)
        first = next(iter(inputs.values()))
        return sample_masks(
            counts,
            self.pretrain_config.budget(sum(counts.values())),
            first.shape[0],
            generator=generator,
            alpha=self.pretrain_config.alpha,
            device=first.device,
        )

    def reconstruct(
        self,
        batch: Mapping[str, torch.Tensor],
        *,
        generator: torch.Generator | None = None,
        plan: MaskPlan | None = None,
    ) -> Reconstruction:
        """Mask the batch's tokens (``plan``, else masks drawn from ``generator``), encode the visible
        ones and decode every modality of the batch."""
        inputs = self._inputs(batch)
        if plan is None:
            if generator is None:
                msg = "pretraining needs a generator for the masks, or a plan of them"
                raise ModelError(msg)
            plan = self.plan_masks(inputs, generator=generator)
        tokens = self.tokenize(inputs)
        sizes = tuple(t.shape[1] for t in tokens.values())
        if plan.modalities != tuple(tokens) or plan.token_counts != sizes:
            msg = f"the mask plan is for {dict(zip(plan.modalities, plan.token_counts, strict=True))} tokens"
            raise ModelError(msg)
        first = next(iter(inputs))
        grid = self.adapter(first).grid(*inputs[first].shape[-2:])
        encoded = self.encode(plan.keep(torch.cat(list(tokens.values()), dim=1)))
        predictions = {m: self._decode(m, encoded, plan, grid) for m in inputs}
        return Reconstruction(predictions, plan)

    def _decode(
        self, modality: str, encoded: torch.Tensor, plan: MaskPlan, grid: tuple[int, int]
    ) -> torch.Tensor:
        decoder = self.output_adapters[modality]
        device = encoded.device.type
        if modality in self.pretrain_config.fp32_decoders and torch.is_autocast_enabled(device):
            # Class logits in reduced precision destabilise the cross-entropy (MultiMAE's fp32 adapters).
            with torch.autocast(device_type=device, enabled=False):
                full: torch.Tensor = decoder(encoded.float(), plan, grid)
                return full
        out: torch.Tensor = decoder(encoded, plan, grid)
        return out

    def losses(self, batch: Mapping[str, torch.Tensor], result: Reconstruction) -> dict[str, torch.Tensor]:
        """Per modality loss on the hidden patches."""
        patch = self.config.patch_size
        out: dict[str, torch.Tensor] = {}
        for m, prediction in result.predictions.items():
            hidden = result.plan.hidden(m)
            if m == "rgb":
                out[m] = rgb_loss(prediction, batch[m], hidden, patch=patch)
            elif m == "depth":
                out[m] = depth_loss(prediction, batch[m], hidden, patch=patch, valid=batch.get("depth_valid"))
            else:
                label_patch = patch // self.config.semseg_stride
                out[m] = semseg_loss(prediction, batch[m], hidden, patch=label_patch)
        return out

    def forward(  # type: ignore[override]
        self,
        batch: Mapping[str, torch.Tensor],
        *,
        generator: torch.Generator | None = None,
        plan: MaskPlan | None = None,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """``(total loss, per-modality losses)`` of one batch under the masks of ``plan``, else masks
        drawn from ``generator``."""
        parts = self.losses(batch, self.reconstruct(batch, generator=generator, plan=plan))
        total = torch.stack(list(parts.values())).sum()
        return total, parts

    def encoder_only(self) -> MultiViT:
        """A plain `MultiViT` with this model's encoder weights (for finetuning or export)."""
        encoder = MultiViT(self.config)
        encoder.load_state_dict(self.encoder_state_dict(), strict=True)
        return encoder


def save_encoder(model: MultiViT, path: Path, *, metadata: Mapping[str, str] | None = None) -> Path:
    """Write the encoder's weights (official MultiViT layout, no decoders) as a safetensors file."""
    from safetensors.torch import save_file

    save_file(model.encoder_state_dict(), str(path), metadata=dict(metadata or {}))
    return path
