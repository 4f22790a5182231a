"""An independent reading of the official MultiMAE encoder, for checking ours against it.

`official_state_dict` builds a state dict with the official key names and shapes (as in a released
checkpoint's ``'model'`` dict) filled with random values; `official_tokens` runs the official forward
pass on such a dict with plain tensor algebra (unfold + matmul patches, explicit softmax attention),
sharing no code with `pickeval.models.deep`.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

CHANNELS = {"rgb": 3, "depth": 1, "pick_location": 1}


def official_sincos(grid: int, dim: int) -> torch.Tensor:
    """The official embedding recipe: a (w, h) meshgrid flattened, read back as (h, w)."""
    grid_w, grid_h = torch.meshgrid(
        torch.arange(grid, dtype=torch.float32), torch.arange(grid, dtype=torch.float32), indexing="ij"
    )
    quarter = dim // 4
    omega = 1.0 / 10000.0 ** (torch.arange(quarter, dtype=torch.float32) / quarter)
    out_w = grid_w.flatten()[:, None] * omega[None]
    out_h = grid_h.flatten()[:, None] * omega[None]
    emb = torch.cat([out_w.sin(), out_w.cos(), out_h.sin(), out_h.cos()], dim=1)  # (h*w, d)
    return emb.reshape(grid, grid, dim).permute(2, 0, 1)[None]


def official_state_dict(
    *,
    dim: int,
    depth: int,
    modalities: tuple[str, ...],
    image_size: int,
    patch: int = 16,
    classes: int = 10,
    class_dim: int = 64,
    global_tokens: int = 1,
    seed: int = 0,
) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)

    def rand(*shape: int) -> torch.Tensor:
        return torch.randn(*shape, generator=g) * 0.05

    grid = image_size // patch
    state: dict[str, torch.Tensor] = {"global_tokens": rand(1, global_tokens, dim)}
    for m in modalities:
        pre = f"input_adapters.{m}."
        state[pre + "pos_emb"] = official_sincos(grid, dim)
        if m == "semseg":
            state[pre + "class_emb.weight"] = rand(classes, class_dim)
            state[pre + "proj.weight"] = rand(dim, class_dim, patch // 4, patch // 4)
        else:
            state[pre + "proj.weight"] = rand(dim, CHANNELS[m], patch, patch)
        state[pre + "proj.bias"] = rand(dim)
    for i in range(depth):
        pre = f"encoder.{i}."
        for norm in ("norm1", "norm2"):
            state[pre + norm + ".weight"] = 1.0 + rand(dim)
            state[pre + norm + ".bias"] = rand(dim)
        state[pre + "attn.qkv.weight"] = rand(3 * dim, dim)
        state[pre + "attn.qkv.bias"] = rand(3 * dim)
        state[pre + "attn.proj.weight"] = rand(dim, dim)
        state[pre + "attn.proj.bias"] = rand(dim)
        state[pre + "mlp.fc1.weight"] = rand(4 * dim, dim)
        state[pre + "mlp.fc1.bias"] = rand(4 * dim)
        state[pre + "mlp.fc2.weight"] = rand(dim, 4 * dim)
        state[pre + "mlp.fc2.bias"] = rand(dim)
    return state


def official_tokens(
    state: dict[str, torch.Tensor], inputs: dict[str, torch.Tensor], *, heads: int
) -> torch.Tensor:
    tokens = []
    for m, x in inputs.items():
        pre = f"input_adapters.{m}."
        if m == "semseg":
            x = state[pre + "class_emb.weight"][x].permute(0, 3, 1, 2)
        weight, bias = state[pre + "proj.weight"], state[pre + "proj.bias"]
        dim, p = weight.shape[0], weight.shape[-1]
        patches = F.unfold(x, kernel_size=p, stride=p).transpose(1, 2)  # (B, L, C p p)
        t = patches @ weight.reshape(dim, -1).T + bias
        rows, cols = x.shape[-2] // p, x.shape[-1] // p
        mode = "bilinear" if m == "semseg" else "bicubic"
        pos = F.interpolate(state[pre + "pos_emb"], size=(rows, cols), mode=mode, align_corners=False)
        tokens.append(t + pos.reshape(1, dim, rows * cols).transpose(1, 2))
    batch = tokens[0].shape[0]
    glob = state["global_tokens"]
    x = torch.cat([*tokens, glob.expand(batch, -1, -1)], dim=1)
    i = 0
    while f"encoder.{i}.norm1.weight" in state:
        x = official_block(state, f"encoder.{i}.", x, heads=heads)
        i += 1
    return x


def _linear(state: dict[str, torch.Tensor], name: str, x: torch.Tensor) -> torch.Tensor:
    return x @ state[name + ".weight"].T + state[name + ".bias"]


def _norm(state: dict[str, torch.Tensor], name: str, x: torch.Tensor) -> torch.Tensor:
    return F.layer_norm(x, (x.shape[-1],), state[name + ".weight"], state[name + ".bias"], eps=1e-6)


def _attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, heads: int) -> torch.Tensor:
    """Explicit softmax attention of ``(B, N, D)`` queries over ``(B, M, D)`` keys and values."""
    batch, n, dim = q.shape
    hd = dim // heads

    def split(t: torch.Tensor) -> torch.Tensor:
        return t.reshape(batch, -1, heads, hd).transpose(1, 2)

    weights = torch.softmax(split(q) @ split(k).transpose(-2, -1) / math.sqrt(hd), dim=-1)
    return (weights @ split(v)).transpose(1, 2).reshape(batch, n, dim)


def official_block(state: dict[str, torch.Tensor], pre: str, x: torch.Tensor, *, heads: int) -> torch.Tensor:
    h = _norm(state, pre + "norm1", x)
    q, k, v = _linear(state, pre + "attn.qkv", h).chunk(3, dim=-1)
    x = x + _linear(state, pre + "attn.proj", _attention(q, k, v, heads))
    h = F.gelu(_linear(state, pre + "mlp.fc1", _norm(state, pre + "norm2", x)))
    return x + _linear(state, pre + "mlp.fc2", h)


def official_decoder(
    state: dict[str, torch.Tensor],
    pre: str,
    encoded: torch.Tensor,
    *,
    ids_keep: torch.Tensor,
    ids_restore: torch.Tensor,
    tasks: list[tuple[str, int]],
    own: str,
    grid: tuple[int, int],
    heads: int,
    channels: int,
    num_global: int = 1,
) -> torch.Tensor:
    """The official ``SpatialOutputAdapter.forward`` (task queries, cross-attention) on a state dict."""
    context = _linear(state, pre + "proj_context", encoded)
    batch, _, dim = context.shape
    without_global = context[:, :-num_global]
    total = sum(n for _, n in tasks)
    mask = state[pre + "mask_token"].expand(batch, total - without_global.shape[1], dim)
    full = torch.cat([without_global, mask], dim=1)
    full = torch.gather(full, 1, ids_restore.unsqueeze(-1).repeat(1, 1, dim))
    pos = F.interpolate(state[pre + "pos_emb"], size=grid, mode="bilinear", align_corners=False)
    pos = pos.reshape(1, dim, -1).transpose(1, 2)
    full = full + torch.cat(
        [state[pre + f"task_embeddings.{t}"].expand(batch, n, dim) + pos for t, n in tasks], 1
    )
    start = 0
    for t, n in tasks:
        if t == own:
            queries = full[:, start : start + n]
        start += n
    kept = torch.gather(full, 1, ids_keep.unsqueeze(-1).repeat(1, 1, dim))
    context = torch.cat([kept, context[:, -num_global:]], dim=1)
    q = _linear(state, pre + "decoder.q", _norm(state, pre + "query_norm", queries))
    k, v = _linear(state, pre + "decoder.kv", _norm(state, pre + "context_norm", context)).chunk(2, dim=-1)
    x = _linear(state, pre + "decoder.proj", _attention(q, k, v, heads))
    x = x + _linear(
        state, pre + "mlp.fc2", F.gelu(_linear(state, pre + "mlp.fc1", _norm(state, pre + "out_norm", x)))
    )
    i = 0
    while f"{pre}decoder_transformer.{i}.norm1.weight" in state:
        x = official_block(state, f"{pre}decoder_transformer.{i}.", x, heads=heads)
        i += 1
    x = _linear(state, pre + "out_proj", x)
    rows, cols = grid
    p = math.isqrt(x.shape[-1] // channels)
    # einops 'b (nh nw) (c ph pw) -> b c (nh ph) (nw pw)'
    return (
        x.reshape(batch, rows, cols, channels, p, p)
        .permute(0, 3, 1, 4, 2, 5)
        .reshape(batch, channels, rows * p, cols * p)
    )
