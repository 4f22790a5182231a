"""Blocks: cross-attention masks, the head's cross-attention block, stochastic depth."""

from __future__ import annotations

import pytest

pytest.importorskip("torch")

import torch

from pickeval.models.deep.blocks import Block, CrossAttention, CrossAttentionBlock, drop_path


def test_masked_context_tokens_do_not_reach_the_queries() -> None:
    torch.manual_seed(0)
    attention = CrossAttention(16, 4).eval()
    queries, context = torch.randn(2, 3, 16), torch.randn(2, 5, 16)
    keep = torch.tensor([[True, True, True, False, False], [True, False, True, True, True]])
    changed = context.clone()
    changed[~keep] = 100.0
    with torch.no_grad():
        torch.testing.assert_close(
            attention(queries, context, context_mask=keep), attention(queries, changed, context_mask=keep)
        )
        assert not torch.allclose(attention(queries, context), attention(queries, changed))


def test_the_cross_attention_block_adds_its_queries_unless_told_not_to() -> None:
    torch.manual_seed(0)
    block = CrossAttentionBlock(16, 2).eval()
    plain = CrossAttentionBlock(16, 2, residual=False).eval()
    plain.load_state_dict(block.state_dict())
    queries, context = torch.randn(2, 1, 16), torch.randn(2, 7, 16)
    with torch.no_grad():
        attended = block.attn(block.query_norm(queries), block.context_norm(context))
        x = attended + queries
        torch.testing.assert_close(block(queries, context), x + block.mlp(block.out_norm(x)))
        torch.testing.assert_close(plain(queries, context), attended + plain.mlp(plain.out_norm(attended)))
    assert set(block.state_dict()) >= {
        "attn.q.weight",
        "attn.kv.weight",
        "query_norm.weight",
        "mlp.fc1.weight",
    }


def test_stochastic_depth_drops_whole_samples_while_training_only() -> None:
    torch.manual_seed(0)
    x = torch.ones(400, 3, 4)
    assert torch.equal(drop_path(x, 0.5, training=False), x)
    dropped = drop_path(x, 0.5, training=True)
    per_sample = dropped.flatten(1)
    assert ((per_sample == 0).all(1) | (per_sample == 2).all(1)).all()  # kept ones scaled by 1 / keep
    assert 120 < int((per_sample == 0).all(1).sum()) < 280
    block = Block(16, 2, drop_path_rate=0.3).eval()
    y = torch.randn(2, 5, 16)
    with torch.no_grad():
        torch.testing.assert_close(block(y), block(y))
