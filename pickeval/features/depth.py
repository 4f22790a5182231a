"""Depth conventions shared by the lake, the features and the crops, and depth normalisation for models.

Conventions (lake, features and crops alike):

- **Units.** Depth images are ``uint16`` millimetres along the camera's optical axis (not the ray
  length). ``0`` means *invalid*: no return (transparent or dark surfaces, edge holes) or, in crops,
  *outside the camera image*. Crops are resized with nearest-neighbour sampling, so every non-zero crop
  pixel is a real measurement and invalid pixels stay exactly ``0``.
- **Floor.** The depth of the tote floor, estimated per scene as :mod:`pickeval.features.tote` describes
  (the floor enclosed by the tote walls, else the far end of the background depth). The features
  table has it as ``floor_depth_m``, the crops table per row as ``floor_depth_mm``.
- **Height.** ``height_m = (floor_depth_mm - depth_mm) / 1000`` for valid pixels: metres above the floor,
  positive for items. A camera looking straight down makes this the physical height.
- **Model input.** :func:`normalise_depth` turns a depth crop into ``(height / max_height_m)`` clipped to
  ``[0, 1]`` with ``0`` on invalid pixels, plus the validity mask as a second channel, so a network can
  tell "on the floor" (height 0, valid) from "unknown" (invalid).
"""

from __future__ import annotations

import numpy as np

from pickeval.errors import ConfigError, DecodeError

INVALID_DEPTH = 0
"""Depth value of invalid pixels, in the lake and in crops."""


def depth_to_mm(depth: np.ndarray) -> np.ndarray:
    """Depth as ``uint16`` millimetres: ``uint16`` passes through, ``float32`` is read as metres."""
    if depth.dtype == np.uint16:
        return depth
    if depth.dtype == np.float32:
        metres = np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0)
        mm: np.ndarray = np.clip(np.rint(metres * 1000.0), 0, 65535).astype(np.uint16)
        return mm
    msg = f"depth must be uint16 millimetres or float32 metres, got dtype {depth.dtype}"
    raise DecodeError(msg)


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
        raise ConfigError(msg)
    valid = depth_mm != INVALID_DEPTH
    heights = (np.float32(floor_depth_mm) - depth_mm.astype(np.float32)) / np.float32(1000.0 * max_height_m)
    heights = np.clip(heights, 0.0, 1.0)
    heights[~valid] = 0.0
    return heights.astype(np.float32), valid.astype(np.float32)
