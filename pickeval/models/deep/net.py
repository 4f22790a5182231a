"""The pick-success network: an encoder over the pick's crops, a query from its pick features, a head.

- The pick features (:mod:`pickeval.models.deep.inputs`) go through an MLP into the pick embedding.
- Token weighting: with ``cross_attention`` the embedding, projected to the encoder's width, queries the
  encoder's patch tokens (the global tokens excluded) with single- or multi-head attention; with
  ``mean`` the patch tokens are averaged.
- The pooled vector (layer-normed) and the pick embedding, concatenated, go through an MLP to one logit.
- The fused model (``expert_dim > 0``): the last ``expert_dim`` entries of the feature vector are the
  expert features; they go through an MLP of their own into the head beside the other two, and never
  into the query (the query says where the pick is; the features say what the pixels hold there).

The encoder is MultiMAE's `MultiViT` with one adapter per modality, or `StackedViT`: every visual
modality as channels of one image through one patch projection (a third of the tokens for three
modalities; the paper's cheaper variant). A frozen encoder runs without gradients and in eval mode.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import nn

from pickeval.errors import ModelError
from pickeval.models.deep.adapters import PatchInputAdapter
from pickeval.models.deep.blocks import Block, init_weights
from pickeval.models.deep.encoder import IMAGE_CHANNELS, EncoderConfig, MultiViT

if TYPE_CHECKING:
    from collections.abc import Mapping

    from pickeval.models.deep.config import DeepConfig, FinetuneSettings

__all__ = ["AttentionPool", "PickSuccessNet", "StackedViT", "build_encoder", "encoder_config"]

STACKED = "stacked"


def encoder_config(config: DeepConfig, modalities: tuple[str, ...], image_size: int) -> EncoderConfig:
    e = config.encoder
    return EncoderConfig(
        dim=e.dim,
        depth=e.depth,
        heads=e.heads,
        patch_size=e.patch_size,
        image_size=image_size,
        modalities=modalities,  # type: ignore[arg-type]
        semseg_classes=e.semseg_classes,
        class_embed_dim=e.class_embed_dim,
        num_global_tokens=e.num_global_tokens,
        mlp_ratio=e.mlp_ratio,
    )


class StackedViT(nn.Module):
    """A ViT over the visual modalities stacked as channels of one image (no semantic map)."""

    def __init__(self, config: EncoderConfig) -> None:
        super().__init__()
        if "semseg" in config.modalities:
            msg = "stacked modalities take images only: the semantic class map has no channels to stack"
            raise ModelError(msg)
        self.config = config
        self.modalities = tuple(config.modalities)
        channels = sum(IMAGE_CHANNELS[m] for m in self.modalities)
        self.adapter = PatchInputAdapter(
            channels, config.dim, patch_size=config.patch_size, image_size=config.image_size
        )
        self.global_tokens = nn.Parameter(torch.zeros(1, config.num_global_tokens, config.dim))
        nn.init.trunc_normal_(self.global_tokens, std=0.02, a=-2.0, b=2.0)
        self.encoder = nn.Sequential(
            *(Block(config.dim, config.heads, mlp_ratio=config.mlp_ratio) for _ in range(config.depth))
        )
        init_weights(self)

    @property
    def num_global_tokens(self) -> int:
        return self.config.num_global_tokens

    def forward(self, inputs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        image = torch.cat([inputs[m] for m in self.modalities], dim=1)
        tokens = self.adapter(image)
        glob = self.global_tokens.expand(tokens.shape[0], -1, -1)
        out: torch.Tensor = self.encoder(torch.cat([tokens, glob], dim=1))
        return out

    def load_multivit(self, state: Mapping[str, torch.Tensor]) -> list[str]:
        """Blocks and global tokens from a MultiViT state dict; the projection from its per-modality
        projections side by side (a stacked image through them is the sum of the per-modality ones).
        Returns the modalities whose projection starts fresh."""
        own = self.state_dict()
        for key, value in state.items():
            if (key.startswith("encoder.") or key == "global_tokens") and key in own:
                own[key] = value
        weights: list[torch.Tensor] = []
        fresh: list[str] = []
        bias = torch.zeros_like(own["adapter.proj.bias"])
        start = 0
        for m in self.modalities:
            width = IMAGE_CHANNELS[m]
            stored = state.get(f"input_adapters.{m}.proj.weight")
            if stored is not None:
                weights.append(stored)
                bias = bias + state[f"input_adapters.{m}.proj.bias"]
            else:
                weights.append(own["adapter.proj.weight"][:, start : start + width])
                fresh.append(m)
            start += width
        own["adapter.proj.weight"] = torch.cat(weights, dim=1)
        own["adapter.proj.bias"] = bias
        self.load_state_dict(own)
        return fresh


def build_encoder(config: EncoderConfig, *, stacked: bool) -> MultiViT | StackedViT:
    return StackedViT(config) if stacked else MultiViT(config)


class AttentionPool(nn.Module):
    """One query per sample attends over the tokens: ``(B, dim)``."""

    def __init__(self, dim: int, query_dim: int, heads: int) -> None:
        super().__init__()
        if dim % heads:
            msg = f"finetune.attention_heads = {heads} does not divide the encoder width {dim}"
            raise ModelError(msg)
        self.heads = heads
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.query = nn.Linear(query_dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.proj = nn.Linear(dim, dim)

    def forward(self, tokens: torch.Tensor, query: torch.Tensor) -> torch.Tensor:
        batch, n, dim = tokens.shape
        head_dim = dim // self.heads
        q = self.query(query).reshape(batch, 1, self.heads, head_dim).transpose(1, 2)
        kv = self.kv(self.norm(tokens)).reshape(batch, n, 2, self.heads, head_dim).permute(2, 0, 3, 1, 4)
        out = F.scaled_dot_product_attention(q, kv[0], kv[1])
        pooled: torch.Tensor = self.proj(out.transpose(1, 2).reshape(batch, dim))
        return pooled


class PickSuccessNet(nn.Module):
    """Encoder + pick embedding + token weighting + head: one success logit per pick."""

    def __init__(
        self,
        encoder: MultiViT | StackedViT,
        *,
        feature_dim: int,
        settings: FinetuneSettings,
        expert_dim: int = 0,
        expert_embed_dim: int = 64,
    ) -> None:
        super().__init__()
        self.encoder = encoder
        self.frozen = settings.encoder == "frozen"
        self.expert_dim = expert_dim
        dim = encoder.config.dim
        self.expert_embed: nn.Sequential | None = (
            nn.Sequential(
                nn.Linear(expert_dim, expert_embed_dim),
                nn.GELU(),
                nn.Linear(expert_embed_dim, expert_embed_dim),
            )
            if expert_dim
            else None
        )
        self.pick_embed = nn.Sequential(
            nn.Linear(feature_dim - expert_dim, settings.pick_embed_dim),
            nn.GELU(),
            nn.Linear(settings.pick_embed_dim, settings.pick_embed_dim),
        )
        self.pool: AttentionPool | None = (
            AttentionPool(dim, settings.pick_embed_dim, settings.attention_heads)
            if settings.pooling == "cross_attention"
            else None
        )
        self.pooled_norm = nn.LayerNorm(dim, eps=1e-6)
        self.head = nn.Sequential(
            nn.Linear(
                dim + settings.pick_embed_dim + (expert_embed_dim if expert_dim else 0), settings.head_hidden
            ),
            nn.GELU(),
            nn.Linear(settings.head_hidden, 1),
        )
        if self.frozen:
            self.encoder.requires_grad_(False)

    def train(self, mode: bool = True) -> PickSuccessNet:
        super().train(mode)
        if self.frozen:
            self.encoder.eval()
        return self

    def forward(self, images: Mapping[str, torch.Tensor], features: torch.Tensor) -> torch.Tensor:
        if self.frozen:
            with torch.no_grad():
                tokens = self.encoder(images)
        else:
            tokens = self.encoder(images)
        patches = tokens[:, : tokens.shape[1] - self.encoder.num_global_tokens]
        pick = features[:, : features.shape[1] - self.expert_dim]
        embedding = self.pick_embed(pick)
        pooled = self.pool(patches, embedding) if self.pool is not None else patches.mean(dim=1)
        parts = [self.pooled_norm(pooled), embedding]
        if self.expert_embed is not None:
            parts.append(self.expert_embed(features[:, features.shape[1] - self.expert_dim :]))
        logit: torch.Tensor = self.head(torch.cat(parts, dim=1))
        return logit.squeeze(1)
