"""Cup features: where each active cup's footprint lands and how planar the surface under its ring is.

Footprints are disks of the cup radius around the projected cup centres (``pickeval.schemas.gripper``),
the cups of all picks of a scene handled at once as a ``(cups, S, S)`` pixel grid. The ring is sampled
like SuctionNet's seal model: ``ring_samples`` angles at the cup radius; its valid samples are
back-projected to 3-D and a plane is fitted per cup. The residual says whether a seal can form; the
tilt of the plane against the approach says whether the cup meets the surface square.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from pickeval.features.geometry import angle_deg, fit_planes
from pickeval.schemas.gripper import active_cups, cup_pixels, cup_radius_pixels

if TYPE_CHECKING:
    from collections.abc import Sequence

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


@dataclass(frozen=True)
class CupLayout:
    """The active cups of ``B`` picks of one scene, pick after pick: centres and footprint radius in
    pixels, and where each pick's cups start (every pick has at least one)."""

    u: np.ndarray  # (M,)
    v: np.ndarray  # (M,)
    radius: np.ndarray  # (M,): the radius of the cup's pick
    starts: np.ndarray  # (B,)

    @classmethod
    def of(cls, picks: Sequence[Pick], intr: Intrinsics) -> tuple[CupLayout | None, list[int]]:
        """The cups of those of ``picks`` (each with a positive depth ``z``) that have an active cup
        and a footprint radius, and which picks those are. The centres are `cup_centres`' own
        arithmetic, element by element, for all cups at once."""
        active = [active_cup_indices(pick) for pick in picks]
        radius = [cup_radius_pixels(pick.cup_radius, pick.z, fx=intr.fx) for pick in picks]
        usable = [i for i, (cups, r) in enumerate(zip(active, radius, strict=True)) if cups.size and r > 0]
        if not usable:
            return None, usable
        sizes = np.array([active[i].size for i in usable], dtype=np.int64)
        chosen = [picks[i] for i in usable]

        def each(values: list[float]) -> np.ndarray:
            return np.repeat(np.array(values, dtype=np.float64), sizes)

        # The angle's cosine and sine per pick as `cup_pixels` takes them (numpy on one value).
        cos_r = each([float(np.cos(p.wrist_rotation)) for p in chosen])
        sin_r = each([float(np.sin(p.wrist_rotation)) for p in chosen])
        cx = np.concatenate([p.cup_x[active[i]] for i, p in zip(usable, chosen, strict=True)])
        cy = np.concatenate([p.cup_y[active[i]] for i, p in zip(usable, chosen, strict=True)])
        depth = each([p.z for p in chosen])
        du = (cos_r * cx - sin_r * cy) * intr.fx / depth
        dv = (sin_r * cx + cos_r * cy) * intr.fy / depth
        layout = cls(
            u=each([p.pixel_u for p in chosen]) + du,
            v=each([p.pixel_v for p in chosen]) + dv,
            radius=each([radius[i] for i in usable]),
            starts=np.concatenate([[0], np.cumsum(sizes)[:-1]]),
        )
        return layout, usable

    @property
    def owner(self) -> np.ndarray:
        """The pick of each cup."""
        sizes = np.diff(np.append(self.starts, len(self.u)))
        return np.repeat(np.arange(len(self.starts)), sizes)

    def per_pick(self, values: np.ndarray) -> np.ndarray:
        """``(B, C)``: each pick's cup values in its cups' order, padded with NaN to the most cups."""
        sizes = np.diff(np.append(self.starts, len(self.u)))
        slots = np.arange(int(sizes.max()))
        index = np.minimum(self.starts[:, None] + slots, len(self.u) - 1)
        return np.where(slots < sizes[:, None], values[index], np.nan)


def footprint_features(
    instances: np.ndarray, cups: CupLayout, targets: np.ndarray, config: FeatureConfig
) -> dict[str, np.ndarray]:
    """Shares of each pick's footprint area on its target, neighbours and background; wholly-on
    counts. Integer pixel counts, so the same for a pick alone as among its scene's candidates."""
    u, v, radius = cups.u, cups.v, cups.radius
    half = int(np.ceil(radius.max())) + 1  # a smaller cup's grid points beyond its radius stay outside
    offsets = np.arange(-half, half + 1)
    base_u = np.floor(u).astype(np.int64)
    base_v = np.floor(v).astype(np.int64)
    cols = base_u[:, None, None] + offsets[None, None, :]
    rows = base_v[:, None, None] + offsets[None, :, None]
    inside = (cols - u[:, None, None]) ** 2 + (rows - v[:, None, None]) ** 2 <= radius[:, None, None] ** 2
    height, width = instances.shape
    in_image = (cols >= 0) & (cols < width) & (rows >= 0) & (rows < height)
    labels = np.full(inside.shape, _OUTSIDE, dtype=np.int64)
    ok = inside & in_image
    # Flat indices into the image: one gather, without materialising broadcast row and column grids.
    flat = rows * width + cols
    labels[ok] = instances.ravel()[flat[ok]]
    target = targets[cups.owner][:, None, None]
    area = inside.sum(axis=(1, 2))
    on_target = (inside & (labels == target)).sum(axis=(1, 2))
    on_neighbour = (inside & (labels != target) & (labels > 0)).sum(axis=(1, 2))
    total = np.add.reduceat(area, cups.starts).astype(np.float64)
    share_target = np.add.reduceat(on_target, cups.starts) / total
    share_neighbour = np.add.reduceat(on_neighbour, cups.starts) / total
    wholly = config.on_target_min_share * area.astype(np.float64)
    return {
        "cups_on_target": np.add.reduceat(on_target >= wholly, cups.starts).astype(np.float64),
        "cups_on_neighbour": np.add.reduceat(on_neighbour >= wholly, cups.starts).astype(np.float64),
        "cup_target_share": share_target,
        "cup_neighbour_share": share_neighbour,
        "cup_background_share": 1.0 - share_target - share_neighbour,
    }


@lru_cache(maxsize=8)
def _ring_directions(samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Cosines and sines of the ring's sample angles, the same for every pick of a setting."""
    angles = np.linspace(0.0, 2.0 * np.pi, samples, endpoint=False)
    cos, sin = np.cos(angles), np.sin(angles)
    cos.flags.writeable = sin.flags.writeable = False
    return cos, sin


def ring_features(
    depth_mm: np.ndarray, cups: CupLayout, approach: np.ndarray, intr: Intrinsics, config: FeatureConfig
) -> dict[str, np.ndarray]:
    """Planarity residual and tilt of each cup's ring, aggregated over each pick's active cups
    (``approach``: the picks' unit approaches, ``(B, 3)``); NaN planarity and tilt for a pick none of
    whose rings has a plane."""
    cos, sin = _ring_directions(config.ring_samples)
    ring_u = np.rint(cups.u[:, None] + cups.radius[:, None] * cos[None, :]).astype(np.int64)
    ring_v = np.rint(cups.v[:, None] + cups.radius[:, None] * sin[None, :]).astype(np.int64)
    height, width = depth_mm.shape
    in_image = (ring_u >= 0) & (ring_u < width) & (ring_v >= 0) & (ring_v < height)
    z_mm = np.zeros(ring_u.shape, dtype=np.float64)
    z_mm[in_image] = depth_mm[ring_v[in_image], ring_u[in_image]]
    valid = z_mm > 0
    z = z_mm / 1000.0
    x = (ring_u.astype(np.float64) - intr.cx) * z / intr.fx
    y = (ring_v.astype(np.float64) - intr.cy) * z / intr.fy
    min_points = max(3, int(np.ceil(_MIN_RING_SHARE * config.ring_samples)))
    normals, rms_m = fit_planes(x, y, z, valid, min_points=min_points)
    tilt = angle_deg(normals, approach[cups.owner])
    samples = np.add.reduceat(valid.sum(axis=1), cups.starts)
    sizes = np.diff(np.append(cups.starts, len(cups.u)))
    planarity, tilts = cups.per_pick(rms_m * 1000.0), cups.per_pick(tilt)
    return {
        "cup_ring_valid_share": samples / (sizes * config.ring_samples),
        "cup_planarity_mean_mm": _mean_of_finite(planarity),
        "cup_planarity_max_mm": _max_of_finite(planarity),
        "cup_tilt_mean_deg": _mean_of_finite(tilts),
        "cup_tilt_max_deg": _max_of_finite(tilts),
    }


def _mean_of_finite(values: np.ndarray) -> np.ndarray:
    """Row means of the finite values of ``(B, C)``, summed left to right (NaN for none): a row's
    mean does not depend on how many columns the others need."""
    total = np.zeros(len(values))
    for column in values.T:
        total += np.where(np.isfinite(column), column, 0.0)
    count = np.isfinite(values).sum(axis=1)
    with np.errstate(invalid="ignore"):
        mean: np.ndarray = np.where(count > 0, total / np.maximum(count, 1), np.nan)
    return mean


def _max_of_finite(values: np.ndarray) -> np.ndarray:
    finite = np.isfinite(values)
    top = np.where(finite, values, -np.inf).max(axis=1)
    return np.where(finite.any(axis=1), top, np.nan)
