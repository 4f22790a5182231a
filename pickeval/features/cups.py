"""Cup features: where each active cup's footprint lands and how planar the surface under its ring is.

Footprints are disks of the cup radius around the projected cup centres (``pickeval.schemas.gripper``),
all cups handled at once as a ``(cups, S, S)`` pixel grid. The ring is sampled like SuctionNet's seal
model: ``ring_samples`` angles at the cup radius; its valid samples are back-projected to 3-D and a
plane is fitted per cup. The residual says whether a seal can form; the tilt of the plane against the
approach says whether the cup meets the surface square.
"""

from __future__ import annotations

from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from pickeval.features.geometry import angle_deg, backproject, fit_depth_planes, unit_approach
from pickeval.schemas.gripper import active_cups, cup_pixels, cup_radius_pixels

if TYPE_CHECKING:
    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick
    from pickeval.schemas.camera import Intrinsics

_MIN_RING_SHARE = 0.25  # a ring with fewer valid samples gives no plane (NaN planarity and tilt)
_OUTSIDE = -1  # label of footprint pixels outside the image: counted as background


def active_cup_indices(pick: Pick) -> np.ndarray:
    """Indices of the activated cups that have logged geometry."""
    return active_cups(pick.cup_mask, pick.gripper_cups)


def cup_centres(pick: Pick, depth_m: float, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, float]:
    """``(u, v, radius_px)`` of the active cups' footprints."""
    active = active_cup_indices(pick)
    u, v = cup_pixels(
        pick.pixel_u,
        pick.pixel_v,
        depth_m,
        pick.wrist_rotation,
        pick.cup_x[active],
        pick.cup_y[active],
        fx=intr.fx,
        fy=intr.fy,
    )
    return u, v, cup_radius_pixels(pick.cup_radius, depth_m, fx=intr.fx)


def footprint_features(
    instances: np.ndarray, u: np.ndarray, v: np.ndarray, radius_px: float, target: int, config: FeatureConfig
) -> dict[str, float]:
    """Shares of the footprint area on the target, neighbours and background; wholly-on counts."""
    half = int(np.ceil(radius_px)) + 1
    offsets = np.arange(-half, half + 1)
    base_u = np.floor(u).astype(np.int64)
    base_v = np.floor(v).astype(np.int64)
    cols = base_u[:, None, None] + offsets[None, None, :]
    rows = base_v[:, None, None] + offsets[None, :, None]
    inside = (cols - u[:, None, None]) ** 2 + (rows - v[:, None, None]) ** 2 <= radius_px**2
    height, width = instances.shape
    in_image = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    labels = np.full(inside.shape, _OUTSIDE, dtype=np.int64)
    ok = inside & in_image
    # Flat indices into the image: one gather, without materialising broadcast row and column grids.
    flat = rows * width + cols
    labels[ok] = instances.ravel()[flat[ok]]
    area = inside.sum(axis=(1, 2)).astype(np.float64)
    on_target = (inside & (labels == target)).sum(axis=(1, 2))
    on_neighbour = (inside & (labels != target) & (labels > 0)).sum(axis=(1, 2))
    total = float(area.sum())
    share_target = on_target.sum() / total
    share_neighbour = on_neighbour.sum() / total
    wholly = config.on_target_min_share
    return {
        "cups_on_target": float(np.count_nonzero(on_target >= wholly * area)),
        "cups_on_neighbour": float(np.count_nonzero(on_neighbour >= wholly * area)),
        "cup_target_share": float(share_target),
        "cup_neighbour_share": float(share_neighbour),
        "cup_background_share": float(1.0 - share_target - share_neighbour),
    }


@lru_cache(maxsize=8)
def _ring_directions(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Cosines and sines of the ring's sample angles, the same for every pick of a setting."""
    angles = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    cos, sin = np.cos(angles), np.sin(angles)
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin


def ring_features(
    depth_mm: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    radius_px: float,
    approach: tuple[float, float, float],
    intr: Intrinsics,
    config: FeatureConfig,
) -> dict[str, float]:
    """Planarity residual and tilt of each cup's ring, aggregated over the active cups."""
    cos, sin = _ring_directions(config.ring_samples)
    ring_u = np.rint(u[:, None] + radius_px * cos[None, :]).astype(np.int64)
    ring_v = np.rint(v[:, None] + radius_px * sin[None, :]).astype(np.int64)
    height, width = depth_mm.shape
    in_image = (ring_u >= 0) & (ring_u < width) & (ring_v >= 0) & (ring_v < height)
    z_mm = np.zeros(ring_u.shape, dtype=np.float64)
    z_mm[in_image] = depth_mm[ring_v[in_image], ring_u[in_image]]
    valid = z_mm > 0
    points = backproject(ring_u.astype(np.float64), ring_v.astype(np.float64), z_mm / 1000.0, intr)
    min_points = max(3, int(np.ceil(_MIN_RING_SHARE * config.ring_samples)))
    normals, rms_m = fit_depth_planes(points, valid, min_points=min_points)
    tilt = angle_deg(normals, unit_approach(approach))
    planarity_mm = rms_m * 1000.0
    has_plane = np.isfinite(planarity_mm)
    if not has_plane.any():
        nan = float("nan")
        return {
            "cup_ring_valid_share": float(valid.mean()),
            "cup_planarity_mean_mm": nan,
            "cup_planarity_max_mm": nan,
            "cup_tilt_mean_deg": nan,
            "cup_tilt_max_deg": nan,
        }
    return {
        "cup_ring_valid_share": float(valid.mean()),
        "cup_planarity_mean_mm": float(planarity_mm[has_plane].mean()),
        "cup_planarity_max_mm": float(planarity_mm[has_plane].max()),
        "cup_tilt_mean_deg": float(tilt[has_plane].mean()),
        "cup_tilt_max_deg": float(tilt[has_plane].max()),
    }
