"""How images become network inputs, the same for pretraining scenes and finetuning crops.

- RGB: ``uint8`` ``(H, W, 3)`` -> float ``(3, H, W)`` standardised with the ImageNet mean and std,
  MultiMAE's pretraining default (so official weights see what they were trained on).
- Depth: robust per-image standardisation, MultiMAE's "truncated depth standardisation": the mean and
  standard deviation of the middle 80 % of the depth values (the lowest and highest 10 % left out), so
  a few far or near outliers do not set the scale. Unlike the official code, invalid pixels (``0``:
  no return, or outside the camera image) are left out of the statistics and come out as ``0`` (the
  truncated mean); the returned validity mask lets the loss skip them too.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from numpy.typing import NDArray

RGB_MEAN = (0.485, 0.456, 0.406)
RGB_STD = (0.229, 0.224, 0.225)
DEPTH_TRIM = 0.1
"""Share of the depth values left out at each end for the statistics."""
_EPS = 1e-6


def normalise_rgb(rgb: np.ndarray | torch.Tensor) -> torch.Tensor:
    """``(H, W, 3)`` uint8 -> ``(3, H, W)`` float32, ImageNet-standardised."""
    image = torch.as_tensor(rgb)
    if image.ndim != 3 or image.shape[2] != 3:
        msg = f"expected an (H, W, 3) RGB image, got shape {tuple(image.shape)}"
        raise ValueError(msg)
    chw = image.permute(2, 0, 1).to(torch.float32) / 255.0
    mean = torch.tensor(RGB_MEAN).view(3, 1, 1)
    std = torch.tensor(RGB_STD).view(3, 1, 1)
    return (chw - mean) / std


def standardise_depth(
    depth: torch.Tensor, valid: torch.Tensor | None = None, *, trim: float = DEPTH_TRIM
) -> torch.Tensor:
    """Per image of a ``(B, 1, H, W)`` (or ``(1, H, W)``) float depth batch: minus the truncated mean,
    over the truncated standard deviation; ``valid`` (same shape, default ``depth > 0``) selects the
    pixels that count, the others become ``0``. An image without valid pixels comes out all zeros."""
    single = depth.ndim == 3
    batch = depth[None] if single else depth
    mask = (batch > 0) if valid is None else (valid[None] if single else valid).bool()
    flat = batch.flatten(1).to(torch.float32)
    flat_mask = mask.flatten(1)
    n = flat_mask.sum(dim=1)
    ordered = torch.where(flat_mask, flat, torch.full_like(flat, torch.inf)).sort(dim=1).values
    lo = (n.to(torch.float32) * trim).floor().long()
    hi = (n.to(torch.float32) * (1.0 - trim)).floor().long()
    hi = torch.maximum(hi, torch.minimum(lo + 1, n))  # at least one value where there is one
    position = torch.arange(flat.shape[1], device=flat.device)[None, :]
    middle = (position >= lo[:, None]) & (position < hi[:, None])
    count = middle.sum(dim=1).clamp(min=1).to(torch.float32)
    values = torch.where(middle, ordered, torch.zeros_like(ordered))
    mean = values.sum(dim=1) / count
    deviation = torch.where(middle, ordered - mean[:, None], torch.zeros_like(ordered))
    var = (deviation**2).sum(dim=1) / (count - 1).clamp(min=1)  # unbiased, as torch.var in the official
    scale = torch.sqrt(var + _EPS)
    shape = (-1,) + (1,) * (batch.ndim - 1)
    out = (batch.to(torch.float32) - mean.view(shape)) / scale.view(shape)
    out = torch.where(mask, out, torch.zeros_like(out))
    return out[0] if single else out


def standardise_depth_mm(depth_mm: NDArray[np.uint16], *, trim: float = DEPTH_TRIM) -> NDArray[np.float32]:
    """`standardise_depth` of one ``(H, W)`` image of integer millimetres (``0`` invalid), in numpy:
    the same truncated statistics from a sort of the integers (a radix sort, several times faster
    than torch's float sort of one small image, which the data workers did per crop); equal to it
    up to float32 rounding of the sums. Returns ``(1, H, W)``."""
    valid = depth_mm > 0
    ordered = np.sort(depth_mm[valid])
    n = ordered.size
    out = np.zeros((1, *depth_mm.shape), np.float32)
    if n == 0:
        return out
    lo = int(np.floor(np.float32(n) * np.float32(trim)))
    hi = int(np.floor(np.float32(n) * np.float32(1.0 - trim)))
    hi = max(hi, min(lo + 1, n))
    middle = ordered[lo:hi].astype(np.float32)
    count = max(middle.size, 1)
    mean = np.float32(middle.sum(dtype=np.float64) / count)
    var = np.float32(np.square(middle - mean, dtype=np.float32).sum(dtype=np.float64) / max(count - 1, 1))
    scale = np.sqrt(var + np.float32(_EPS))
    out[0][valid] = (depth_mm[valid].astype(np.float32) - mean) / scale
    return out


_RGB_LUT: NDArray[np.float32] | None = None


def normalise_rgb_lut(rgb: NDArray[np.uint8]) -> NDArray[np.float32]:
    """`normalise_rgb` of one ``(H, W, 3)`` uint8 image by table lookup: the 256 values of each channel
    normalised once (by `normalise_rgb` itself, so the result is the same to the bit), then gathered;
    a fraction of the float arithmetic per crop. Returns ``(3, H, W)``."""
    global _RGB_LUT
    if _RGB_LUT is None:
        ramp = np.repeat(np.arange(256, dtype=np.uint8)[:, None, None], 3, axis=2)  # (256, 1, 3)
        _RGB_LUT = np.ascontiguousarray(normalise_rgb(ramp).numpy()[:, :, 0])  # (3, 256)
    lut = _RGB_LUT
    return np.stack([lut[c][rgb[:, :, c]] for c in range(3)])
