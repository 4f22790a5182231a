"""Input adapters: one per modality, each turning its image into patch tokens plus position embeddings.

- `PatchInputAdapter`: a ``Conv2d`` with kernel = stride = patch size over a ``(B, C, H, W)`` float image
  (RGB 3 channels, depth 1, the pick-location image 1), as MultiMAE's ``PatchedInputAdapter``.
- `SemSegInputAdapter`: an integer class map at ``1 / stride`` of the image resolution (stride 4 in
  MultiMAE) through a learned class embedding (``class_emb``, 64 wide), then a patch projection of
  ``patch_size / stride`` pixels, as MultiMAE's ``SemSegInputAdapter``.

Both store the fixed sin-cos embedding of the config's image size as the non-trainable parameter
``pos_emb`` (the official name and shape ``(1, dim, grid, grid)``) and interpolate it to each input's grid,
bicubic for images and bilinear for the class map as the official adapters do, so other crop sizes work.
There are no learned modality embeddings in the official input adapters; the decoders have them.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from pickeval.errors import ModelError
from pickeval.models.deep.posemb import flatten_grid, sincos_2d


def _grid(size: int, step: int, *, what: str) -> int:
    if size % step or size < step:
        msg = f"{what} of {size} px is not a positive multiple of the {step}-px patches; crop to a multiple"
        raise ModelError(msg)
    return size // step


class PatchInputAdapter(nn.Module):
    """Tokens of a ``(B, channels, H, W)`` float image: ``(B, H/p * W/p, dim)``, row-major."""

    def __init__(self, channels: int, dim: int, *, patch_size: int, image_size: int) -> None:
        super().__init__()
        self.channels = channels
        self.patch_size = patch_size
        grid = image_size // patch_size
        self.pos_emb = nn.Parameter(sincos_2d(grid, grid, dim), requires_grad=False)
        self.proj = nn.Conv2d(channels, dim, kernel_size=patch_size, stride=patch_size)

    def grid(self, height: int, width: int) -> tuple[int, int]:
        """Patch rows and columns of an input of ``height x width`` pixels."""
        return (
            _grid(height, self.patch_size, what="an image height"),
            _grid(width, self.patch_size, what="an image width"),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.channels:
            msg = f"expected a (B, {self.channels}, H, W) image, got shape {tuple(x.shape)}"
            raise ModelError(msg)
        rows, cols = self.grid(x.shape[2], x.shape[3])
        patches = self.proj(x).flatten(2).transpose(1, 2)
        pos = F.interpolate(self.pos_emb, size=(rows, cols), mode="bicubic", align_corners=False)
        tokens: torch.Tensor = patches + flatten_grid(pos)
        return tokens


class SemSegInputAdapter(nn.Module):
    """Tokens of a ``(B, H/stride, W/stride)`` integer class map: ``(B, H/p * W/p, dim)``."""

    def __init__(
        self,
        classes: int,
        dim: int,
        *,
        patch_size: int,
        image_size: int,
        stride: int = 4,
        class_dim: int = 64,
    ) -> None:
        super().__init__()
        self.classes = classes
        self.stride = stride
        self.label_patch = max(1, patch_size // stride)
        grid = image_size // (stride * self.label_patch)
        self.pos_emb = nn.Parameter(sincos_2d(grid, grid, dim), requires_grad=False)
        self.class_emb = nn.Embedding(classes, class_dim)
        nn.init.trunc_normal_(self.class_emb.weight, std=0.02, a=-2.0, b=2.0)
        self.proj = nn.Conv2d(class_dim, dim, kernel_size=self.label_patch, stride=self.label_patch)

    def grid(self, height: int, width: int) -> tuple[int, int]:
        """Patch rows and columns of a class map of ``height x width`` labels."""
        return (
            _grid(height, self.label_patch, what="a class-map height"),
            _grid(width, self.label_patch, what="a class-map width"),
        )

    def forward(self, labels: torch.Tensor) -> torch.Tensor:
        if labels.ndim != 3 or labels.dtype not in (torch.int64, torch.int32):
            msg = (
                f"expected a (B, H/{self.stride}, W/{self.stride}) integer class map, "
                f"got {labels.dtype} {tuple(labels.shape)}"
            )
            raise ModelError(msg)
        rows, cols = self.grid(labels.shape[1], labels.shape[2])
        embedded = self.class_emb(labels).permute(0, 3, 1, 2)
        patches = self.proj(embedded).flatten(2).transpose(1, 2)
        pos = F.interpolate(self.pos_emb, size=(rows, cols), mode="bilinear", align_corners=False)
        tokens: torch.Tensor = patches + flatten_grid(pos)
        return tokens


InputAdapter = PatchInputAdapter | SemSegInputAdapter
