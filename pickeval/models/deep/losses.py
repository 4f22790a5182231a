"""MultiMAE's reconstruction losses, on the hidden patches only.

Each loss is a mean over the hidden pixels of a sample, then a mean over the samples that have any
(a sample whose modality is wholly visible adds nothing), as the official ``Masked*Loss`` classes:

- RGB: squared error against the per-patch normalised image (each patch minus its mean over its
  standard deviation, all channels together: MultiMAE's ``norm_rgb`` target);
- depth: absolute error against the standardised depth (`pickeval.models.deep.normalise`), over valid
  pixels only when a validity mask is given;
- semantics: cross-entropy of the class logits at the class map's resolution.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

_EPS = 1e-6


def patchify(image: torch.Tensor, patch: int) -> torch.Tensor:
    """``(B, C, H, W)`` -> ``(B, H/p * W/p, p * p * C)``, patches row-major."""
    batch, channels, height, width = image.shape
    rows, cols = height // patch, width // patch
    x = image.reshape(batch, channels, rows, patch, cols, patch).permute(0, 2, 4, 3, 5, 1)
    return x.reshape(batch, rows * cols, patch * patch * channels)


def _mean_over_hidden(per_patch_sum: torch.Tensor, per_patch_count: torch.Tensor) -> torch.Tensor:
    """Per sample total over hidden pixels / their number, then the mean over samples having any."""
    total = per_patch_sum.sum(dim=1)
    count = per_patch_count.sum(dim=1)
    has = count > 0
    if not bool(has.any()):
        return per_patch_sum.sum() * 0.0  # keeps the graph; nothing hidden, nothing to learn
    return (total[has] / count[has]).mean()


def rgb_loss(
    prediction: torch.Tensor, rgb: torch.Tensor, hidden: torch.Tensor, *, patch: int
) -> torch.Tensor:
    """MSE against per-patch normalised ``rgb`` ``(B, 3, H, W)`` on the ``hidden`` ``(B, n)`` patches."""
    target = patchify(rgb.float(), patch)
    mean = target.mean(dim=-1, keepdim=True)
    var = target.var(dim=-1, keepdim=True)
    target = (target - mean) / torch.sqrt(var + _EPS)
    error = (patchify(prediction.float(), patch) - target) ** 2
    channels = rgb.shape[1]
    weight = hidden.float()
    return _mean_over_hidden(error.sum(dim=-1) / channels * weight, weight * (patch * patch))


def depth_loss(
    prediction: torch.Tensor,
    depth: torch.Tensor,
    hidden: torch.Tensor,
    *,
    patch: int,
    valid: torch.Tensor | None = None,
) -> torch.Tensor:
    """L1 against standardised ``depth`` ``(B, 1, H, W)`` on hidden patches (and ``valid`` pixels)."""
    error = (patchify(prediction.float(), patch) - patchify(depth.float(), patch)).abs()
    pixels = torch.ones_like(error) if valid is None else patchify(valid.float(), patch)
    weight = hidden.float()[:, :, None] * pixels
    return _mean_over_hidden((error * weight).sum(dim=-1), weight.sum(dim=-1))


def semseg_loss(
    logits: torch.Tensor, labels: torch.Tensor, hidden: torch.Tensor, *, patch: int
) -> torch.Tensor:
    """Cross-entropy of ``(B, K, h, w)`` logits against ``(B, h, w)`` labels on hidden patches (``patch``
    labels a side)."""
    per_pixel = F.cross_entropy(logits.float(), labels, reduction="none")[:, None]  # (B, 1, h, w)
    per_patch = patchify(per_pixel, patch).sum(dim=-1)
    weight = hidden.float()
    return _mean_over_hidden(per_patch * weight, weight * (patch * patch))
