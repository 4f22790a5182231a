"""Surface features at the pick point: normal, curvature, roughness, depth gradient.

The patch is the square of half side ``surface_radius_px`` around the pick pixel. Normal, roughness and
curvature use the target's valid pixels only (the item's own surface); the gradient uses every valid
pixel, so that a nearby edge to a neighbour or the floor shows in it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pickeval.features.geometry import OPTICAL_AXIS, angle_deg, backproject, fit_depth_planes, unit_approach

if TYPE_CHECKING:
    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick
    from pickeval.schemas.camera import Intrinsics

_MIN_PLANE_POINTS = 6
_MIN_QUADRIC_POINTS = 12

NAN = float("nan")


def surface_features(
    depth_mm: np.ndarray,
    instances: np.ndarray | None,
    pick: Pick,
    intr: Intrinsics,
    config: FeatureConfig,
) -> dict[str, float]:
    height, width = depth_mm.shape
    cu, cv = round(pick.pixel_u), round(pick.pixel_v)
    r = config.surface_radius_px
    # One pixel more on each side for the central differences of the gradient.
    u0, u1 = max(cu - r - 1, 0), min(cu + r + 2, width)
    v0, v1 = max(cv - r - 1, 0), min(cv + r + 2, height)
    patch = depth_mm[v0:v1, u0:u1].astype(np.float64)
    out = {"depth_gradient_mm_per_px": _mean_gradient(patch)}

    inner_u0, inner_u1 = max(cu - r, 0), min(cu + r + 1, width)
    inner_v0, inner_v1 = max(cv - r, 0), min(cv + r + 1, height)
    inner = (slice(inner_v0 - v0, inner_v1 - v0), slice(inner_u0 - u0, inner_u1 - u0))
    z_mm = patch[inner]
    use = z_mm > 0
    if instances is not None:
        use &= instances[inner_v0:inner_v1, inner_u0:inner_u1] == pick.target_instance_id
    rows, cols = np.nonzero(use)  # row-major, the order of z_mm[use]
    pu = (cols + inner_u0).astype(np.float64)
    pv = (rows + inner_v0).astype(np.float64)
    points = backproject(pu, pv, z_mm[use] / 1000.0, intr)
    normals, rms = fit_depth_planes(
        points[None], np.ones((1, len(points)), bool), min_points=_MIN_PLANE_POINTS
    )
    out["surface_normal_angle_deg"] = float(angle_deg(normals, OPTICAL_AXIS)[0])
    out["approach_normal_angle_deg"] = float(angle_deg(normals, unit_approach(pick.approach))[0])
    out["surface_roughness_mm"] = float(rms[0] * 1000.0)
    out["surface_curvature_per_m"] = _quadric_mean_curvature(points)
    return out


def _mean_gradient(patch: np.ndarray) -> float:
    """Mean gradient magnitude (mm/px) over pixels whose four neighbours have valid depth."""
    if patch.shape[0] < 3 or patch.shape[1] < 3:
        return NAN
    gu = (patch[1:-1, 2:] - patch[1:-1, :-2]) / 2.0
    gv = (patch[2:, 1:-1] - patch[:-2, 1:-1]) / 2.0
    ok = (patch[1:-1, 2:] > 0) & (patch[1:-1, :-2] > 0) & (patch[2:, 1:-1] > 0) & (patch[:-2, 1:-1] > 0)
    if not ok.any():
        return NAN
    return float(np.hypot(gu[ok], gv[ok]).mean())


def _quadric_mean_curvature(points: np.ndarray) -> float:
    """``|H|`` in 1/m of ``z = a x² + b y² + c xy + d x + e y + f`` fitted around the points' centroid."""
    if len(points) < _MIN_QUADRIC_POINTS:
        return NAN
    centred = points - points.mean(axis=0)
    x, y, z = centred[:, 0], centred[:, 1], centred[:, 2]
    design = np.stack([x * x, y * y, x * y, x, y, np.ones_like(x)], axis=1)
    coef, *_ = np.linalg.lstsq(design, z, rcond=None)
    a, b, c, d, e = coef[:5]
    fxx, fyy, fxy, fx, fy = 2.0 * a, 2.0 * b, c, d, e
    numerator = (1.0 + fy * fy) * fxx - 2.0 * fx * fy * fxy + (1.0 + fx * fx) * fyy
    return float(abs(numerator / (2.0 * (1.0 + fx * fx + fy * fy) ** 1.5)))
