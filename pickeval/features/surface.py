"""Surface features at the pick point: normal, curvature, roughness, depth gradient.

The patch is the square of half side ``surface_radius_px`` around the pick pixel. Normal, roughness and
curvature use the target's valid pixels only (the item's own surface); the gradient uses every valid
pixel, so that a nearby edge to a neighbour or the floor shows in it.

The picks of a scene are handled at once: their patches are stacked as ``(B, S, S)`` windows of the
depth image, zero (invalid) outside the image, and every fit is a batch of closed-form least squares
whose sums run along a row's own fixed number of slots. A pick's values do not depend on the picks
beside it, so one pick alone gets what it gets among its scene's candidates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pickeval.features.geometry import OPTICAL_AXIS, angle_deg, fit_planes, windows

if TYPE_CHECKING:
    from pickeval.features.config import FeatureConfig
    from pickeval.schemas.camera import Intrinsics

_MIN_PLANE_POINTS = 6
_MIN_QUADRIC_POINTS = 12
# A quadric whose scaled normal equations are this ill-conditioned is solved by an SVD of its points.
_MAX_QUADRIC_CONDITION = 1e8

NAN = float("nan")


def surface_features(
    depth_mm: np.ndarray,
    instances: np.ndarray | None,
    pixels: tuple[np.ndarray, np.ndarray],
    targets: np.ndarray,
    approach: np.ndarray,
    intr: Intrinsics,
    config: FeatureConfig,
) -> dict[str, np.ndarray]:
    """The surface features of ``B`` picks of one scene: ``pixels`` their rounded pick pixels
    ``(cu, cv)``, ``targets`` their target ids, ``approach`` their unit approaches ``(B, 3)``."""
    cu, cv = pixels
    r = config.surface_radius_px
    # One pixel more on each side for the central differences of the gradient.
    patch = windows(depth_mm, cu, cv, r + 1).astype(np.float64)
    out = {"depth_gradient_mm_per_px": _mean_gradient(patch)}

    z_mm = patch[:, 1:-1, 1:-1].reshape(len(cu), -1)
    use = z_mm > 0
    if instances is not None:
        use &= windows(instances, cu, cv, r).reshape(len(cu), -1) == targets[:, None]
    offsets = np.arange(-r, r + 1, dtype=np.float64)
    pu = np.broadcast_to(cu[:, None, None] + offsets[None, None, :], (len(cu), 2 * r + 1, 2 * r + 1))
    pv = np.broadcast_to(cv[:, None, None] + offsets[None, :, None], (len(cu), 2 * r + 1, 2 * r + 1))
    z = z_mm / 1000.0
    x = (pu.reshape(len(cu), -1) - intr.cx) * z / intr.fx
    y = (pv.reshape(len(cu), -1) - intr.cy) * z / intr.fy
    normals, rms = fit_planes(x, y, z, use, min_points=_MIN_PLANE_POINTS)
    out["surface_normal_angle_deg"] = angle_deg(normals, OPTICAL_AXIS)
    out["approach_normal_angle_deg"] = angle_deg(normals, approach)
    out["surface_roughness_mm"] = rms * 1000.0
    out["surface_curvature_per_m"] = quadric_mean_curvature(x, y, z, use)
    return out


def _mean_gradient(patch: np.ndarray) -> np.ndarray:
    """Mean gradient magnitude (mm/px) of each ``(S, S)`` patch over its inner pixels whose four
    neighbours have valid depth (NaN where none has)."""
    gu = (patch[:, 1:-1, 2:] - patch[:, 1:-1, :-2]) / 2.0
    gv = (patch[:, 2:, 1:-1] - patch[:, :-2, 1:-1]) / 2.0
    ok = (
        (patch[:, 1:-1, 2:] > 0)
        & (patch[:, 1:-1, :-2] > 0)
        & (patch[:, 2:, 1:-1] > 0)
        & (patch[:, :-2, 1:-1] > 0)
    )
    b = len(patch)
    magnitude = np.where(ok, np.hypot(gu, gv), 0.0).reshape(b, -1).sum(axis=-1)
    count = ok.reshape(b, -1).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean: np.ndarray = np.where(count > 0, magnitude / count, np.nan)
    return mean


def quadric_mean_curvature(x: np.ndarray, y: np.ndarray, z: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """``|H|`` in 1/m of ``z = a x² + b y² + c xy + d x + e y + f`` fitted around each row's centroid
    of its valid slots; NaN for a row of fewer than 12 valid points.

    Least squares by the normal equations of the design with unit-norm columns (metres squared and
    metres differ by orders of magnitude), one 6 x 6 system a row; a row whose system is
    ill-conditioned (points nearly on a line) is solved as ``np.linalg.lstsq`` solves it instead."""
    w = valid.astype(np.float64)
    counts = w.sum(axis=-1)
    out = np.full(len(x), np.nan)
    rows = np.flatnonzero(counts >= _MIN_QUADRIC_POINTS)
    if rows.size == 0:
        return out
    w, counts = w[rows], counts[rows]
    cx, cy, cz = ((c[rows] - ((c[rows] * w).sum(axis=-1) / counts)[:, None]) * w for c in (x, y, z))
    raw = np.stack([cx * cx, cy * cy, cx * cy, cx, cy, w], axis=1)  # (R, 6, N): invalid slots 0
    scale = np.sqrt((raw * raw).sum(axis=-1))
    scale[scale == 0] = 1.0
    design = raw / scale[:, :, None]
    gram = (design[:, :, None, :] * design[:, None, :, :]).sum(axis=-1)
    rhs = (design * cz[:, None, :]).sum(axis=-1)
    eigen = np.linalg.eigvalsh(gram)
    good = eigen[:, 0] > eigen[:, -1] / _MAX_QUADRIC_CONDITION
    coef = np.empty_like(rhs)
    if good.any():
        coef[good] = np.linalg.solve(gram[good], rhs[good][:, :, None])[:, :, 0] / scale[good]
    for i in np.flatnonzero(~good):
        keep = w[i] > 0
        coef[i], *_ = np.linalg.lstsq(raw[i][:, keep].T, cz[i][keep], rcond=None)
    a, b, c, d, e = coef[:, :5].T
    fxx, fyy, fxy, fx, fy = 2.0 * a, 2.0 * b, c, d, e
    numerator = (1.0 + fy * fy) * fxx - 2.0 * fx * fy * fxy + (1.0 + fx * fx) * fyy
    out[rows] = np.abs(numerator / (2.0 * (1.0 + fx * fx + fy * fy) ** 1.5))
    return out
