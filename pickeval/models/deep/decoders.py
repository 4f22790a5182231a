"""Pretraining decoders: one shallow spatial cross-attention decoder per modality (MultiMAE's
``SpatialOutputAdapter``, with its parameter names).

A decoder projects the encoder's tokens to its own width (``proj_context``), puts a learned
``mask_token`` at every hidden position, and adds to every token the decoder's fixed sin-cos position
embedding and a learned embedding of the token's modality (``task_embeddings``: the official code's only
modality embeddings). Its queries are its own modality's tokens (visible ones carry what the encoder
made of them, hidden ones only the mask token and their position); they cross-attend to the visible
tokens and the global tokens (``decoder``, with ``query_norm``, ``context_norm``; then ``out_norm`` and
``mlp``), pass ``depth`` self-attention blocks (``decoder_transformer``) and become patch pixels
(``out_proj``): ``channels`` values per pixel of a ``patch_size / stride`` square.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import torch.nn.functional as F
from torch import nn

from pickeval.errors import ModelError
from pickeval.models.deep.blocks import Block, CrossAttention, Mlp, layer_norm
from pickeval.models.deep.posemb import flatten_grid, sincos_2d

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.models.deep.masking import MaskPlan


class SpatialDecoder(nn.Module):
    """Predicts a ``(B, channels, rows * p, cols * p)`` map of one modality from encoded visible tokens."""

    def __init__(
        self,
        modality: str,
        channels: int,
        *,
        encoder_dim: int,
        context_modalities: Sequence[str],
        dim: int = 256,
        depth: int = 2,
        heads: int = 8,
        patch_size: int = 16,
        stride: int = 1,
        image_size: int = 224,
        mlp_ratio: float = 4.0,
    ) -> None:
        super().__init__()
        self.modality = modality
        self.channels = channels
        self.patch = max(1, patch_size // stride)  # output pixels per patch side
        self.task_embeddings = nn.ParameterDict(
            {m: nn.Parameter(torch.zeros(1, 1, dim)) for m in context_modalities}
        )
        for embedding in self.task_embeddings.values():
            nn.init.trunc_normal_(embedding, std=0.02, a=-2.0, b=2.0)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, dim))
        grid = image_size // patch_size
        self.pos_emb = nn.Parameter(sincos_2d(grid, grid, dim), requires_grad=False)
        self.decoder = CrossAttention(dim, heads)
        self.context_norm = layer_norm(dim)
        self.query_norm = layer_norm(dim)
        self.out_norm = layer_norm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.decoder_transformer: nn.Module = (
            nn.Sequential(*(Block(dim, heads, mlp_ratio=mlp_ratio) for _ in range(depth)))
            if depth > 0
            else nn.Identity()
        )
        self.out_proj = nn.Linear(dim, channels * self.patch * self.patch)
        self.proj_context = nn.Linear(encoder_dim, dim)

    def _embedding(self, modality: str, positions: torch.Tensor) -> torch.Tensor:
        if modality not in self.task_embeddings:
            return positions
        embedded: torch.Tensor = positions + self.task_embeddings[modality]
        return embedded

    def forward(self, encoded: torch.Tensor, plan: MaskPlan, grid: tuple[int, int]) -> torch.Tensor:
        """``encoded``: the encoder's output for the visible tokens of ``plan`` followed by its global
        tokens; ``grid``: patch rows and columns, the same for every modality of the plan."""
        rows, cols = grid
        if any(n != rows * cols for n in plan.token_counts):
            msg = (
                f"decoders need the same {rows} x {cols} patch grid for every modality, "
                f"got {plan.token_counts} tokens"
            )
            raise ModelError(msg)
        context = self.proj_context(encoded)
        batch, dim = context.shape[0], context.shape[2]
        seen = context[:, : plan.budget]
        glob = context[:, plan.budget :]
        hidden = self.mask_token.expand(batch, plan.total - plan.budget, dim)
        full = torch.cat([seen, hidden], dim=1)
        full = torch.gather(full, 1, plan.ids_restore[:, :, None].expand(-1, -1, dim))
        positions = flatten_grid(F.interpolate(self.pos_emb, size=grid, mode="bilinear", align_corners=False))
        full = full + torch.cat([self._embedding(m, positions) for m in plan.modalities], dim=1)
        if self.modality in plan.modalities:
            start, end = plan.span(self.modality)
            queries = full[:, start:end]
        else:  # a modality that is not among the inputs: queries from position and modality alone
            queries = self._embedding(self.modality, positions + self.mask_token).expand(batch, -1, -1)
        keys = torch.cat([plan.keep(full), glob], dim=1)
        x = self.decoder(self.query_norm(queries), self.context_norm(keys))
        x = x + self.mlp(self.out_norm(x))
        x = self.out_proj(self.decoder_transformer(x))
        p, c = self.patch, self.channels
        image = x.reshape(batch, rows, cols, c, p, p).permute(0, 3, 1, 4, 2, 5)
        out: torch.Tensor = image.reshape(batch, c, rows * p, cols * p)
        return out
