"""Depth conventions, the tote floor and the tote rectangle, and depth normalisation for models.

Conventions (lake, features and crops alike):

- **Units.** Depth images are ``uint16`` millimetres along the camera's optical axis (not the ray
  length). ``0`` means *invalid*: no return (transparent or dark surfaces, edge holes) or, in crops,
  *outside the camera image*. Crops are resized with nearest-neighbour sampling, so every non-zero crop
  pixel is a real measurement and invalid pixels stay exactly ``0``.
- **Floor.** The tote floor is the farthest large surface a top-down camera sees: its depth is the
  ``floor_percentile`` (default 98th) of the scene's valid depth, robust to a few far outliers (holes
  through the floor, noise). The crops table stores it per row (``floor_depth_mm``).
- **Height.** ``height_m = (floor_depth_mm - depth_mm) / 1000`` for valid pixels: metres above the floor,
  positive for items. A camera looking straight down makes this the physical height.
- **Model input.** :func:`normalise_depth` turns a depth crop into ``(height / max_height_m)`` clipped to
  ``[0, 1]`` with ``0`` on invalid pixels, plus the validity mask as a second channel, so a network can
  tell "on the floor" (height 0, valid) from "unknown" (invalid).
- **Tote rectangle.** The tote's inner walls are assumed axis-aligned in the image (the camera is mounted
  over the tote). Inside the tote lie the floor (valid depth within ``floor_tolerance_mm`` of the floor
  depth) and the items (instance pixels); walls and rim are neither. The rectangle spans the columns
  (rows) of which at least ``TOTE_LINE_SHARE`` are such pixels, to within ``3`` px; stray pixels outside
  the tote do not widen it. Where none is found, the image border stands in for the wall.
  Assumption: nothing outside the tote is as far from the camera as the tote floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

INVALID_DEPTH = 0
"""Depth value of invalid pixels, in the lake and in crops."""

_FLOOR_SUBSAMPLE = 3  # every 3rd row and column: the percentile of ~35k pixels is stable to 1 mm
TOTE_LINE_SHARE = 0.2


@dataclass(frozen=True)
class ToteRect:
    """Inner tote rectangle in pixels, ``u0 <= u <= u1`` and ``v0 <= v <= v1``."""

    u0: float
    v0: float
    u1: float
    v1: float
    from_floor: bool  # False: the image frame stood in (floor hidden or not found)

    def wall_distance(self, u: float, v: float) -> float:
        """Pixels from ``(u, v)`` to the nearest side; negative outside the rectangle."""
        return float(min(u - self.u0, self.u1 - u, v - self.v0, self.v1 - v))


def depth_to_mm(depth: np.ndarray) -> np.ndarray:
    """Depth as ``uint16`` millimetres: ``uint16`` passes through, ``float32`` is read as metres."""
    if depth.dtype == np.uint16:
        return depth
    if depth.dtype == np.float32:
        metres = np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0)
        return np.clip(np.rint(metres * 1000.0), 0, 65535).astype(np.uint16)
    msg = f"depth must be uint16 millimetres or float32 metres, got dtype {depth.dtype}"
    raise ValueError(msg)


def estimate_floor_mm(depth_mm: np.ndarray, *, percentile: float) -> float:
    """Depth of the tote floor in mm (``NaN`` when the image has no valid depth): the nearest-rank
    ``percentile`` of the valid depth on a 3-px grid."""
    sample = depth_mm[::_FLOOR_SUBSAMPLE, ::_FLOOR_SUBSAMPLE]
    valid = sample[sample != INVALID_DEPTH]
    if valid.size == 0:
        return float("nan")
    rank = round(percentile / 100.0 * (valid.size - 1))
    return float(np.partition(valid, rank)[rank])


def estimate_tote_rect(
    depth_mm: np.ndarray, instances: np.ndarray | None, floor_mm: float, *, tolerance_mm: float
) -> ToteRect:
    """The tote's inner rectangle from floor and item pixels (see the module docstring)."""
    height, width = depth_mm.shape
    frame = ToteRect(0.0, 0.0, float(width - 1), float(height - 1), from_floor=False)
    if not np.isfinite(floor_mm):
        return frame
    step = _FLOOR_SUBSAMPLE
    sample = depth_mm[::step, ::step]
    low, high = max(floor_mm - tolerance_mm, 1.0), floor_mm + tolerance_mm  # 0 (invalid) stays out
    inside = (sample >= low) & (sample <= high)
    if instances is not None:
        inside |= instances[::step, ::step] != 0
    cols = np.flatnonzero(inside.mean(axis=0) >= TOTE_LINE_SHARE)
    rows = np.flatnonzero(inside.mean(axis=1) >= TOTE_LINE_SHARE)
    if cols.size == 0 or rows.size == 0:
        return frame
    return ToteRect(
        float(cols[0] * step), float(rows[0] * step), float(cols[-1] * step), float(rows[-1] * step), True
    )


def height_m(depth_mm: np.ndarray, floor_mm: float) -> np.ndarray:
    """Height above the floor in metres as ``float32``; ``NaN`` on invalid pixels."""
    out = (np.float32(floor_mm) - depth_mm.astype(np.float32)) / np.float32(1000.0)
    out[depth_mm == INVALID_DEPTH] = np.nan
    return out


def normalise_depth(
    depth_mm: np.ndarray, floor_depth_mm: float, *, max_height_m: float = 0.4
) -> tuple[np.ndarray, np.ndarray]:
    """Model input from a depth crop: ``(height / max_height_m clipped to [0, 1], valid mask)``.

    Both are ``float32`` arrays of the crop's shape; invalid pixels are ``0`` in the first and ``0`` in
    the mask. ``floor_depth_mm`` is the crop row's ``floor_depth_mm``.
    """
    if max_height_m <= 0:
        msg = f"max_height_m must be positive, got {max_height_m}"
        raise ValueError(msg)
    valid = depth_mm != INVALID_DEPTH
    heights = (np.float32(floor_depth_mm) - depth_mm.astype(np.float32)) / np.float32(1000.0 * max_height_m)
    heights = np.clip(heights, 0.0, 1.0)
    heights[~valid] = 0.0
    return heights.astype(np.float32), valid.astype(np.float32)
