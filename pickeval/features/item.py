"""Item and placement features of the target segment: shape, class, height, occlusion, neighbours.

Everything after locating the target works on a window around its bounding box, so the cost grows
with the item, not with the image. What depends on the pick point (neighbours) is computed for all
picks of a scene at once.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import cv2
import numpy as np

from pickeval.features.depth import INVALID_DEPTH, height_m
from pickeval.features.geometry import windows
from pickeval.features.stats import median

if TYPE_CHECKING:
    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick, SceneContext, SceneObservation
    from pickeval.features.target import TargetRegion
    from pickeval.schemas.camera import Intrinsics

NAN = float("nan")


@dataclass(frozen=True)
class SegmentShape:
    """What the shape features know of the target segment alone (the same for every pick on it)."""

    values: dict[str, float]  # area, box, aspect ratio, solidity, components
    centroid_u: float
    centroid_v: float


def segment_shape(region: TargetRegion) -> SegmentShape:
    mask = region.mask
    area = region.area
    # The outer contours hold every extreme pixel: hull and min-area rectangle need no more.
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    hull = cv2.convexHull(np.concatenate(contours))
    (_, _), (side_a, side_b), _ = cv2.minAreaRect(hull)
    # minAreaRect spans pixel centres: a w x h block of pixels gives (w - 1, h - 1).
    long_side, short_side = max(side_a, side_b) + 1.0, min(side_a, side_b) + 1.0
    hull_mask = np.zeros_like(mask)
    cv2.fillConvexPoly(hull_mask, hull, 1)
    components, _ = cv2.connectedComponents(mask, connectivity=8)
    moments = cv2.moments(mask, binaryImage=True)
    values = {
        "segment_area_px": float(area),
        "bbox_width_px": float(region.x1 - region.x0),
        "bbox_height_px": float(region.y1 - region.y0),
        "aspect_ratio": float(long_side / short_side),
        "solidity": float(min(area / max(int(np.count_nonzero(hull_mask)), 1), 1.0)),
        "segment_components": float(components - 1),
    }
    return SegmentShape(
        values, region.x0 + moments["m10"] / moments["m00"], region.y0 + moments["m01"] / moments["m00"]
    )


def shape_features(shape: SegmentShape, pick: Pick, intr: Intrinsics) -> dict[str, float]:
    """The target's shape features with those of the pick on it (centroid distance, area at its depth)."""
    area = shape.values["segment_area_px"]
    distance = float(np.hypot(pick.pixel_u - shape.centroid_u, pick.pixel_v - shape.centroid_v))
    out = {
        **shape.values,
        "centroid_distance_px": distance,
        "centroid_distance_norm": distance / float(np.sqrt(area / np.pi)),
    }
    if pick.z > 0:
        pixel_cm2 = (pick.z * 100.0 / intr.fx) * (pick.z * 100.0 / intr.fy)
        out["segment_area_cm2"] = float(area * pixel_cm2)
    return out


def class_features(obs: SceneObservation, target: int) -> dict[str, float]:
    """Semantic class and confidence; empty when the segments table does not know the target."""
    if target not in obs.segment_class:
        return {}
    return {
        "semantic_class": float(obs.segment_class[target]),
        "segment_confidence": float(obs.segment_confidence.get(target, NAN)),
    }


def height_features(region: TargetRegion, ctx: SceneContext, target: int) -> dict[str, float]:
    """Valid-depth share, median height and height rank of the target."""
    assert ctx.depth_mm is not None
    # The target's depths first, then heights of its measured pixels alone (in the same order).
    depth = ctx.depth_mm[region.y0 : region.y1, region.x0 : region.x1][region.mask.view(bool)]
    measured = depth[depth != INVALID_DEPTH]
    # `height_m` of measured pixels (no invalid one to mark); all finite unless the floor is unknown.
    heights = (np.float32(ctx.floor_mm) - measured.astype(np.float32)) / np.float32(1000.0)
    on_target = heights if np.isfinite(ctx.floor_mm) else heights[:0]
    out = {"segment_valid_depth_share": on_target.size / depth.size}
    mean = NAN
    if on_target.size:
        out["segment_height_m"] = _median_height(measured, ctx.floor_mm)
        mean = float(on_target.mean())
    # The target's own mean uses all its pixels: a small target may fall between the grid samples.
    rank = ctx.height_rank(target, mean)
    out["height_rank"] = rank
    count = ctx.item_count
    if np.isfinite(rank):
        out["height_rank_norm"] = float((rank - 1.0) / (count - 1.0)) if count > 1 else 0.0
    return out


def _median_height(measured: np.ndarray, floor_mm: float) -> float:
    """`median` of the heights of ``measured`` (valid ``uint16`` depths), found by counting depths:
    `height_m` falls as the depth grows, so the middle heights are the heights of the middle depths,
    and a count over the target's few hundred millimetres costs less than sorting its pixels."""
    low = int(measured.min())
    cumulative = np.cumsum(np.bincount(measured - low))
    half = measured.size // 2
    ranks = [half] if measured.size % 2 else [half - 1, half]
    middle = low + np.searchsorted(cumulative, ranks, side="right")
    return median(height_m(middle.astype(np.uint16), floor_mm))


def occlusion_share(
    region: TargetRegion, instances: np.ndarray, ctx: SceneContext, target: int, config: FeatureConfig
) -> float:
    """Share of the target's border pixels that an item higher than the target next to it covers.

    An item resting on the target hides part of it: there the target's visible border runs along the
    other item, which stands higher than the target surface beside it. The segmentation leaves a gap
    between touching segments (the perception erodes every border), so a border pixel counts as covered
    when a pixel of another segment within ``occlusion_ring_px`` (Euclidean) of it is higher, by
    ``occlusion_margin_mm``, than the target's highest surface within the same distance of that pixel.
    The border is the target's 4-connected inner boundary, the edges of holes included (an item lying
    across the target leaves one); its pixels on the image border are not part of it. NaN when the
    target has no valid depth, 0 for a target without border pixels."""
    reach = config.occlusion_ring_px
    height, width = instances.shape
    x0, y0 = max(region.x0 - reach, 0), max(region.y0 - reach, 0)
    x1, y1 = min(region.x1 + reach, width), min(region.y1 + reach, height)
    labels = instances[y0:y1, x0:x1]
    heights = ctx.heights(y0, y1, x0, x1)
    on_target = labels == target
    target_valid = on_target & np.isfinite(heights)
    if not target_valid.any():
        return NAN
    target_u8 = on_target.view(np.uint8)
    # Erosion pads with the maximum: target pixels on the image border stay interior, not border.
    border = on_target & ~cv2.erode(target_u8, _CROSS).astype(bool)
    total = int(np.count_nonzero(border))
    if total == 0:
        return 0.0
    disk = _disk(reach)
    # The target's highest surface within reach of each pixel is what a neighbour there is compared to.
    target_heights = np.where(target_valid, heights, np.float32(-np.inf))
    reference = cv2.dilate(target_heights, disk, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    margin_m = np.float32(config.occlusion_margin_mm / 1000.0)
    with np.errstate(invalid="ignore"):
        higher = (labels != 0) & ~on_target & (heights > reference + margin_m)
    covered = border & cv2.dilate(higher.view(np.uint8), disk, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return float(np.count_nonzero(covered) / total)


_CROSS = cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3))


@lru_cache(maxsize=8)
def _disk(radius: int) -> np.ndarray:
    """Structuring element of the pixels within ``radius`` (Euclidean) of the centre."""
    offsets = np.arange(-radius, radius + 1)
    disk = (offsets[:, None] ** 2 + offsets[None, :] ** 2 <= radius * radius).astype(np.uint8)
    disk.flags.writeable = False
    return disk


def neighbours_in_radius(
    instances: np.ndarray,
    pixels: tuple[np.ndarray, np.ndarray, np.ndarray],
    targets: np.ndarray,
    intr: Intrinsics,
    config: FeatureConfig,
    *,
    top: int,
) -> np.ndarray:
    """Distinct other segments with a pixel within ``neighbour_radius_m`` of each pick point, for ``B``
    picks of one scene: ``pixels`` their ``(u, v, z)`` (pixel coordinates and depth in metres),
    ``targets`` their target ids, ``top`` the image's largest instance id. Integer counts of each
    pick's own disk, the same for a pick alone as among its scene's candidates."""
    u, v, z = pixels
    radius = config.neighbour_radius_m * intr.fx / z
    height, width = instances.shape
    r = np.ceil(radius).astype(np.int64)
    reach = int(r.max())
    cu, cv = np.rint(u).astype(np.int64), np.rint(v).astype(np.int64)
    offsets = np.arange(-reach, reach + 1)
    rows, cols = cv[:, None] + offsets, cu[:, None] + offsets  # (B, S) each
    # Rows and columns of each pick's own square window, inside the image; the disk's two terms.
    row_ok = (np.abs(offsets) <= r[:, None]) & (rows >= 0) & (rows < height)
    col_ok = (np.abs(offsets) <= r[:, None]) & (cols >= 0) & (cols < width)
    dy2, dx2 = (rows - v[:, None]) ** 2, (cols - u[:, None]) ** 2
    take = (
        row_ok[:, :, None]
        & col_ok[:, None, :]
        & (dx2[:, None, :] + dy2[:, :, None] <= (radius * radius)[:, None, None])
    )
    labels = windows(instances, cu, cv, reach).astype(np.int64)
    labels += (top + 1) * np.arange(len(u))[:, None, None]  # one id space a pick
    seen = np.zeros((len(u), top + 1), dtype=bool)
    seen.ravel()[labels[take]] = True
    seen[:, 0] = False
    inside = (targets >= 0) & (targets <= top)
    seen[np.flatnonzero(inside), targets[inside]] = False
    counts: np.ndarray = seen.sum(axis=1).astype(np.float64)
    return counts
