"""Small vectorised 3-D helpers: back-projection, batched plane fits, angles."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pickeval.schemas.camera import Intrinsics

OPTICAL_AXIS = np.array([0.0, 0.0, 1.0])


def backproject(u: np.ndarray, v: np.ndarray, z_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """Camera-frame points ``(..., 3)`` in metres from pixel coordinates and depth along the axis."""
    x = (u - intr.cx) * z_m / intr.fx
    y = (v - intr.cy) * z_m / intr.fy
    return np.stack([x, y, z_m], axis=-1)


def fit_depth_planes(
    points: np.ndarray, valid: np.ndarray, *, min_points: int
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares planes ``z = z0 + a (x - x0) + b (y - y0)`` through batches of points.

    Residuals are measured in depth (along the optical axis), as a seal sees them: a ring across a step
    leaves a large residual however the plane is tilted. ``points`` is ``(B, N, 3)`` in camera
    coordinates, ``valid`` ``(B, N)``. Returns ``(normals (B, 3), rms (B,))``: unit normals of the
    planes and the RMS depth residual (unit of the points); rows with fewer than ``min_points`` valid
    points, or points on a line, are ``NaN``.
    """
    w = valid.astype(np.float64)
    counts = w.sum(axis=1)
    safe = np.maximum(counts, 1.0)
    mean = (points * w[..., None]).sum(axis=1) / safe[:, None]
    d = (points - mean[:, None, :]) * w[..., None]
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    sxx, syy, sxy = (dx * dx).sum(1), (dy * dy).sum(1), (dx * dy).sum(1)
    sxz, syz = (dx * dz).sum(1), (dy * dz).sum(1)
    det = sxx * syy - sxy * sxy
    # Points on a line (or one point) leave the slope undetermined: relative tolerance on the determinant.
    ok = (counts >= min_points) & (det > 1e-9 * np.maximum(sxx * syy, 1e-30))
    safe_det = np.where(ok, det, 1.0)
    a = (sxz * syy - syz * sxy) / safe_det
    b = (syz * sxx - sxz * sxy) / safe_det
    residual = dz - a[:, None] * dx - b[:, None] * dy
    rms = np.sqrt((residual * residual).sum(axis=1) / safe)
    normals = np.stack([-a, -b, np.ones_like(a)], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    normals[~ok] = np.nan
    rms[~ok] = np.nan
    return normals, rms


def angle_deg(normals: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Unsigned angle in degrees between (batches of) lines and ``direction``; a normal's sign is ignored."""
    unit = direction / np.linalg.norm(direction)
    cos = np.abs(normals @ unit)
    angle: np.ndarray = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    return angle


def unit_approach(approach: tuple[float, float, float]) -> np.ndarray:
    """The approach as a unit vector; the optical axis when it is missing or zero."""
    vec = np.asarray(approach, dtype=np.float64)
    norm = float(np.linalg.norm(vec)) if np.all(np.isfinite(vec)) else 0.0
    return vec / norm if norm > 0 else OPTICAL_AXIS.copy()
