"""Where the cups of a multi-cup gripper land in the top-down image.

Convention shared by the cell, the features and the models: the gripper frame has its origin at the
pick point, x along the wrist axis and y across it, both in metres. ``wrist_rotation`` turns the gripper
frame about the camera's optical axis, counter-clockwise from the image ``u`` (column) axis towards the
image ``v`` (row) axis. Cups are projected along the optical axis at the depth of the pick point (the
approach tilt is small for a top-down cell and is ignored here).
"""

from __future__ import annotations

import numpy as np

from pickeval.errors import DecodeError


def cup_pixels(
    pixel_u: float,
    pixel_v: float,
    depth_m: float,
    wrist_rotation: float,
    cup_x: np.ndarray,
    cup_y: np.ndarray,
    *,
    fx: float,
    fy: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Image coordinates ``(u, v)`` of every cup centre, as float arrays."""
    if depth_m <= 0:
        msg = f"depth of the pick point must be positive, got {depth_m} m"
        raise DecodeError(msg)
    cos_r, sin_r = np.cos(wrist_rotation), np.sin(wrist_rotation)
    cx = np.asarray(cup_x, dtype=np.float64)
    cy = np.asarray(cup_y, dtype=np.float64)
    du = (cos_r * cx - sin_r * cy) * fx / depth_m
    dv = (sin_r * cx + cos_r * cy) * fy / depth_m
    return pixel_u + du, pixel_v + dv


def cup_radius_pixels(cup_radius: float, depth_m: float, *, fx: float) -> float:
    """Radius of a cup footprint in pixels at ``depth_m``."""
    return float(cup_radius * fx / depth_m)


def active_cups(cup_mask: int, cup_count: int) -> np.ndarray:
    """Indices of the cups whose bit is set in ``cup_mask``."""
    return np.array([i for i in range(cup_count) if (cup_mask >> i) & 1], dtype=np.int64)
