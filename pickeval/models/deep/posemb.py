"""Fixed 2-D sine-cosine position embeddings (MoCo v3 style), laid out as MultiMAE stores them.

The embedding is a ``(1, dim, rows, cols)`` map: a quarter of the channels is ``sin(row * w_k)``, one
``cos(row * w_k)``, one ``sin(col * w_k)`` and one ``cos(col * w_k)``, with ``w_k = T^(-k / (dim/4))``.
That is the official layout for the square grids MultiMAE builds (its ``build_2d_sincos_posemb``), so a
checkpoint's stored ``pos_emb`` equals the one built here and tokens match bit for bit. Adapters store
it at the config's image size and interpolate it to the grid of each input, as the official code does.
"""

from __future__ import annotations

import torch

from pickeval.errors import ConfigError

TEMPERATURE = 10000.0


def sincos_2d(rows: int, cols: int, dim: int, *, temperature: float = TEMPERATURE) -> torch.Tensor:
    """The ``(1, dim, rows, cols)`` float32 embedding of a ``rows x cols`` grid of patches."""
    if dim % 4:
        msg = f"a 2-D sin-cos position embedding needs a width divisible by 4, got {dim}"
        raise ConfigError(msg)
    if rows < 1 or cols < 1:
        msg = f"a position embedding needs a grid of at least 1 x 1 patches, got {rows} x {cols}"
        raise ConfigError(msg)
    quarter = dim // 4
    omega = 1.0 / temperature ** (torch.arange(quarter, dtype=torch.float32) / quarter)
    row = torch.arange(rows, dtype=torch.float32)[:, None] * omega  # (rows, quarter)
    col = torch.arange(cols, dtype=torch.float32)[:, None] * omega  # (cols, quarter)
    row_part = torch.cat([torch.sin(row), torch.cos(row)], dim=1)[:, None, :].expand(rows, cols, 2 * quarter)
    col_part = torch.cat([torch.sin(col), torch.cos(col)], dim=1)[None, :, :].expand(rows, cols, 2 * quarter)
    grid = torch.cat([row_part, col_part], dim=2)  # (rows, cols, dim)
    return grid.permute(2, 0, 1).unsqueeze(0).contiguous()


def flatten_grid(embedding: torch.Tensor) -> torch.Tensor:
    """``(1, dim, rows, cols)`` -> ``(1, rows * cols, dim)``, row-major like the patch tokens."""
    return embedding.flatten(2).transpose(1, 2)
