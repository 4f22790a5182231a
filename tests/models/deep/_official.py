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
    dim = x.shape[-1]
    hd = dim // heads
    i = 0
    while f"encoder.{i}.norm1.weight" in state:

        def w(name: str, i: int = i) -> torch.Tensor:
            return state[f"encoder.{i}.{name}"]

        h = F.layer_norm(x, (dim,), w("norm1.weight"), w("norm1.bias"), eps=1e-6)
        qkv = (h @ w("attn.qkv.weight").T + w("attn.qkv.bias")).reshape(batch, -1, 3, heads, hd)
        q, k, v = qkv.permute(2, 0, 3, 1, 4)
        attn = torch.softmax(q @ k.transpose(-2, -1) / math.sqrt(hd), dim=-1)
        out = (attn @ v).transpose(1, 2).reshape(batch, -1, dim)
        x = x + out @ w("attn.proj.weight").T + w("attn.proj.bias")
        h = F.layer_norm(x, (dim,), w("norm2.weight"), w("norm2.bias"), eps=1e-6)
        h = F.gelu(h @ w("mlp.fc1.weight").T + w("mlp.fc1.bias"))
        x = x + h @ w("mlp.fc2.weight").T + w("mlp.fc2.bias")
        i += 1
    return x
