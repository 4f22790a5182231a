"""Pre-norm transformer blocks with MultiMAE's parameter names, on ``scaled_dot_product_attention``.

`Block` is the encoder's (and the decoders') self-attention block: ``x + attn(norm1(x))`` then
``x + mlp(norm2(x))``, LayerNorm eps 1e-6, qkv bias, GELU MLP of ``mlp_ratio`` times the width. Its
parameters are named as in the official code (``norm1``, ``attn.qkv``, ``attn.proj``, ``norm2``,
``mlp.fc1``, ``mlp.fc2``) so official state dicts load unchanged. `CrossAttention` has the official
``q`` / ``kv`` / ``proj`` layout; `CrossAttentionBlock` wraps it for heads that query encoder tokens.

Attention runs through ``torch.nn.functional.scaled_dot_product_attention`` (fused kernels on GPU) with
its default scale ``head_dim ** -0.5``, the official scale, so outputs equal the official explicit
softmax up to float rounding.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from pickeval.errors import ConfigError

LAYER_NORM_EPS = 1e-6


def layer_norm(dim: int) -> nn.LayerNorm:
    return nn.LayerNorm(dim, eps=LAYER_NORM_EPS)


def _check_heads(dim: int, heads: int) -> int:
    if heads < 1 or dim % heads:
        msg = f"width {dim} is not divisible by {heads} attention heads; pick heads dividing the width"
        raise ConfigError(msg)
    return dim // heads


class Mlp(nn.Module):
    """``fc2(gelu(fc1(x)))``: the transformer's feed-forward part."""

    def __init__(self, dim: int, hidden: int, *, out_dim: int | None = None) -> None:
        super().__init__()
        self.fc1 = nn.Linear(dim, hidden)
        self.act = nn.GELU()
        self.fc2 = nn.Linear(hidden, out_dim or dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.fc2(self.act(self.fc1(x)))
        return out


class Attention(nn.Module):
    """Multi-head self-attention with one fused ``qkv`` projection."""

    def __init__(self, dim: int, heads: int, *, qkv_bias: bool = True) -> None:
        super().__init__()
        self.heads = heads
        self.head_dim = _check_heads(dim, heads)
        self.qkv = nn.Linear(dim, 3 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        batch, tokens, dim = x.shape
        qkv = self.qkv(x).reshape(batch, tokens, 3, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)
        out = F.scaled_dot_product_attention(q, k, v)
        result: torch.Tensor = self.proj(out.transpose(1, 2).reshape(batch, tokens, dim))
        return result


class CrossAttention(nn.Module):
    """Multi-head attention of queries ``x`` over ``context`` (official ``q`` / ``kv`` layout).

    ``context_mask`` (``(B, M)`` bool, True = attend) excludes context tokens, e.g. padding.
    """

    def __init__(self, dim: int, heads: int, *, qkv_bias: bool = True) -> None:
        super().__init__()
        self.heads = heads
        self.head_dim = _check_heads(dim, heads)
        self.q = nn.Linear(dim, dim, bias=qkv_bias)
        self.kv = nn.Linear(dim, 2 * dim, bias=qkv_bias)
        self.proj = nn.Linear(dim, dim)

    def forward(
        self, x: torch.Tensor, context: torch.Tensor, *, context_mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        batch, queries, dim = x.shape
        keys = context.shape[1]
        q = self.q(x).reshape(batch, queries, self.heads, self.head_dim).transpose(1, 2)
        kv = self.kv(context).reshape(batch, keys, 2, self.heads, self.head_dim).permute(2, 0, 3, 1, 4)
        k, v = kv.unbind(0)
        mask = context_mask[:, None, None, :] if context_mask is not None else None
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        result: torch.Tensor = self.proj(out.transpose(1, 2).reshape(batch, queries, dim))
        return result


def drop_path(x: torch.Tensor, rate: float, *, training: bool) -> torch.Tensor:
    """Stochastic depth: drop a residual branch per sample with probability ``rate`` while training."""
    if rate == 0.0 or not training:
        return x
    keep = 1.0 - rate
    shape = (x.shape[0],) + (1,) * (x.ndim - 1)
    return x * x.new_empty(shape).bernoulli_(keep) / keep


class Block(nn.Module):
    """Pre-norm self-attention block (official ``Block``)."""

    def __init__(
        self,
        dim: int,
        heads: int,
        *,
        mlp_ratio: float = 4.0,
        qkv_bias: bool = True,
        drop_path_rate: float = 0.0,
    ) -> None:
        super().__init__()
        self.norm1 = layer_norm(dim)
        self.attn = Attention(dim, heads, qkv_bias=qkv_bias)
        self.norm2 = layer_norm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.drop_path_rate = drop_path_rate

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rate, training = self.drop_path_rate, self.training
        x = x + drop_path(self.attn(self.norm1(x)), rate, training=training)
        return x + drop_path(self.mlp(self.norm2(x)), rate, training=training)


class CrossAttentionBlock(nn.Module):
    """Queries attend to normalised context, then a pre-norm MLP.

    ``query_norm``, ``context_norm``, ``attn``, ``out_norm``, ``mlp``. With ``residual`` (default) the
    attention output is added to the queries; without it the block returns attention output plus MLP,
    as MultiMAE's spatial decoders do (their queries carry no content of their own).
    """

    def __init__(
        self, dim: int, heads: int, *, mlp_ratio: float = 4.0, qkv_bias: bool = True, residual: bool = True
    ) -> None:
        super().__init__()
        self.query_norm = layer_norm(dim)
        self.context_norm = layer_norm(dim)
        self.attn = CrossAttention(dim, heads, qkv_bias=qkv_bias)
        self.out_norm = layer_norm(dim)
        self.mlp = Mlp(dim, int(dim * mlp_ratio))
        self.residual = residual

    def forward(
        self, queries: torch.Tensor, context: torch.Tensor, *, context_mask: torch.Tensor | None = None
    ) -> torch.Tensor:
        x = self.attn(self.query_norm(queries), self.context_norm(context), context_mask=context_mask)
        if self.residual:
            x = x + queries
        out: torch.Tensor = x + self.mlp(self.out_norm(x))
        return out


def init_weights(module: nn.Module) -> None:
    """MultiMAE's initialisation: xavier-uniform linears (``qkv`` and ``kv`` per part), zero biases,
    unit LayerNorms, patch projections initialised like linears (as in MAE)."""
    for name, m in module.named_modules():
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
            parts = 3 if name.endswith("qkv") else 2 if name.endswith("kv") else 1
            if parts > 1:
                bound = (6.0 / (m.weight.shape[0] // parts + m.weight.shape[1])) ** 0.5
                nn.init.uniform_(m.weight, -bound, bound)
        elif isinstance(m, nn.LayerNorm):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Conv2d) and name.endswith("proj"):
            nn.init.xavier_uniform_(m.weight.view(m.weight.shape[0], -1))
