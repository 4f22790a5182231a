"""Small vectorised helpers: image windows, batched plane fits, angles, the unit approach."""

from __future__ import annotations

import math

import numpy as np

OPTICAL_AXIS = np.array([0.0, 0.0, 1.0])


def windows(image: np.ndarray, cu: np.ndarray, cv: np.ndarray, half: int) -> np.ndarray:
    """``(B, 2 half + 1, 2 half + 1)`` windows of ``image`` centred on the integer pixels ``(cu, cv)``;
    pixels outside the image are 0 (invalid depth, background instance)."""
    height, width = image.shape
    side = 2 * half + 1
    out = np.zeros((len(cu), side, side), dtype=image.dtype)
    # One slice a window: a fancy-indexed gather of every pixel costs several times more.
    for b, (u, v) in enumerate(zip(cu.tolist(), cv.tolist(), strict=True)):
        u0, v0 = max(u - half, 0), max(v - half, 0)
        u1, v1 = min(u + half + 1, width), min(v + half + 1, height)
        if u0 < u1 and v0 < v1:
            out[b, v0 - v + half : v1 - v + half, u0 - u + half : u1 - u + half] = image[v0:v1, u0:u1]
    return out


def fit_planes(
    x: np.ndarray, y: np.ndarray, z: np.ndarray, valid: np.ndarray, *, min_points: int
) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares planes ``z = z0 + a (x - x0) + b (y - y0)`` through batches of points.

    Residuals are measured in depth (along the optical axis), as a seal sees them: a ring across a step
    leaves a large residual however the plane is tilted. The points are three ``(B, N)`` camera
    coordinate arrays, ``N`` slots a row, ``valid`` ``(B, N)`` saying which slots hold a point (the
    others are ignored, whatever their coordinates). Returns ``(normals (B, 3), rms (B,))``: unit
    normals of the planes and the RMS depth residual (unit of the points); rows with fewer than
    ``min_points`` valid points, or points on a line, are ``NaN``.

    A row's result depends on its own slots alone, bit for bit: every sum runs along the last axis
    of a contiguous array, so a pick fitted alone and the same pick among its scene's candidates get
    the same plane (the per-pick and the candidate features agree exactly).
    """
    w = valid.astype(np.float64)
    counts = w.sum(axis=-1)
    safe = np.maximum(counts, 1.0)
    dx, dy, dz = ((c - ((c * w).sum(axis=-1) / safe)[:, None]) * w for c in (x, y, z))
    sxx, syy, sxy = (dx * dx).sum(-1), (dy * dy).sum(-1), (dx * dy).sum(-1)
    sxz, syz = (dx * dz).sum(-1), (dy * dz).sum(-1)
    det = sxx * syy - sxy * sxy
    # Points on a line (or one point) leave the slope undetermined: relative tolerance on the determinant.
    ok = (counts >= min_points) & (det > 1e-9 * np.maximum(sxx * syy, 1e-30))
    safe_det = np.where(ok, det, 1.0)
    a = (sxz * syy - syz * sxy) / safe_det
    b = (syz * sxx - sxz * sxy) / safe_det
    residual = dz - a[:, None] * dx - b[:, None] * dy
    rms = np.sqrt((residual * residual).sum(axis=-1) / safe)
    norm = np.sqrt(a * a + b * b + 1.0)
    normals = np.stack([-a / norm, -b / norm, 1.0 / norm], axis=1)
    normals[~ok] = np.nan
    rms[~ok] = np.nan
    return normals, rms


def angle_deg(normals: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Unsigned angle in degrees between (batches of) lines and ``direction`` (one ``(3,)`` or one a
    row); a normal's sign is ignored. Row by row, without a matrix product: a row's angle does not
    depend on the rows beside it."""
    unit = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    cos = np.abs(
        normals[..., 0] * unit[..., 0] + normals[..., 1] * unit[..., 1] + normals[..., 2] * unit[..., 2]
    )
    angle: np.ndarray = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    return angle


def unit_approach(approach: tuple[float, float, float]) -> tuple[float, float, float]:
    """The approach as a unit vector; the optical axis when it is missing or zero. Plain floats:
    numpy's cost per call on one vector is most of a pick's own work."""
    x, y, z = approach
    norm = math.sqrt(x * x + y * y + z * z) if all(map(math.isfinite, approach)) else 0.0
    return (x / norm, y / norm, z / norm) if norm > 0 else (0.0, 0.0, 1.0)
