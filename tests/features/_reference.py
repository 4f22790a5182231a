"""The expert features of one pick as they were computed before the scene's picks were batched: each
window read and each plane and quadric fitted for one pick alone (``np.linalg.lstsq`` on its valid
points). The reference that `pickeval.features.expert.scene_features` is checked against, value by
value; the steps that did not change (target shape, occlusion, class, the ring's sample angles) are
the package's own. The pick-by-pick flow of `reference_features` is a frozen copy of the old
`pick_features` on purpose: the batched flow is checked against it, not against itself."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from pickeval.features import item
from pickeval.features.cups import _ring_directions, active_cup_indices, cup_centres
from pickeval.features.expert import FeatureRow, _with_pick_depth
from pickeval.features.stats import distinct, median

if TYPE_CHECKING:
    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick, SceneContext, SceneObservation
    from pickeval.features.target import TargetRegion
    from pickeval.schemas.camera import Intrinsics

OPTICAL_AXIS = np.array([0.0, 0.0, 1.0])
_MIN_PLANE_POINTS = 6
_MIN_QUADRIC_POINTS = 12
_MIN_RING_SHARE = 0.25
_OUTSIDE = -1
NAN = float("nan")


def backproject(u: np.ndarray, v: np.ndarray, z_m: np.ndarray, intr: Intrinsics) -> np.ndarray:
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


def neighbours_in_radius(instances: np.ndarray, pick: Pick, intr: Intrinsics, config: FeatureConfig) -> float:
    """Distinct other segments with a pixel within ``neighbour_radius_m`` of the pick point."""
    radius = config.neighbour_radius_m * intr.fx / pick.z
    height, width = instances.shape
    r = int(np.ceil(radius))
    cu, cv = round(pick.pixel_u), round(pick.pixel_v)
    u0, u1 = max(cu - r, 0), min(cu + r + 1, width)
    v0, v1 = max(cv - r, 0), min(cv + r + 1, height)
    rows, cols = np.arange(v0, v1)[:, None], np.arange(u0, u1)[None, :]
    disk = (cols - pick.pixel_u) ** 2 + (rows - pick.pixel_v) ** 2 <= radius * radius
    ids = distinct(instances[v0:v1, u0:u1][disk])
    return float(np.count_nonzero((ids != 0) & (ids != pick.target_instance_id)))


def height_features(region: TargetRegion, ctx: SceneContext, target: int) -> dict[str, float]:
    """Valid-depth share, median height and height rank of the target."""
    local = ctx.heights(region.y0, region.y1, region.x0, region.x1)
    heights = local[region.mask.astype(bool)]
    valid = np.isfinite(heights)
    out = {"segment_valid_depth_share": np.count_nonzero(valid) / valid.size}
    mean = NAN
    if valid.any():
        on_target = heights[valid]
        out["segment_height_m"] = median(on_target)
        mean = float(on_target.mean())
    # The target's own mean uses all its pixels: a small target may fall between the grid samples.
    rank = height_rank(ctx, target, mean)
    out["height_rank"] = rank
    count = ctx.item_count
    if np.isfinite(rank):
        out["height_rank_norm"] = float((rank - 1.0) / (count - 1.0)) if count > 1 else 0.0
    return out


def height_rank(ctx: SceneContext, instance_id: int, mean_height: float) -> float:
    """Rank of a segment of ``mean_height`` among the others, 1 = highest; NaN when unknown."""
    means = ctx.instance_mean_height
    if means is None or not np.isfinite(mean_height):
        return float("nan")
    others = np.delete(means, [0, instance_id]) if instance_id < means.size else means[1:]
    return float(1 + np.count_nonzero(others[np.isfinite(others)] > mean_height))


def _placement(pick: Pick, ctx: SceneContext, intr: Intrinsics) -> dict[str, float]:
    assert ctx.tote is not None
    cu, cv = round(pick.pixel_u), round(pick.pixel_v)
    window = ctx.heights(max(cv - 1, 0), cv + 2, max(cu - 1, 0), cu + 2)
    valid = window[np.isfinite(window)]
    # Where the depth has a hole at the pick pixel, the picker's own z still says how high it is.
    pick_height = median(valid) if valid.size else (ctx.floor_mm / 1000.0 - pick.z)
    wall_px = ctx.tote.wall_distance(pick.pixel_u, pick.pixel_v)
    return {
        "pick_height_m": pick_height,
        "wall_distance_px": wall_px,
        "wall_distance_m": wall_px * pick.z / intr.fx,
    }


def _cup_features(
    row: FeatureRow,
    pick: Pick,
    depth: np.ndarray | None,
    instances: np.ndarray | None,
    intr: Intrinsics,
    config: FeatureConfig,
) -> None:
    u, v, radius_px = cup_centres(pick, pick.z, intr)
    if u.size == 0 or not radius_px > 0:
        row.fail("no_active_cups")
        return
    if instances is not None:
        row.update(footprint_features(instances, u, v, radius_px, pick.target_instance_id, config))
    if depth is not None:
        row.update(ring_features(depth, u, v, radius_px, pick.approach, intr, config))
        if math.isnan(row.values["cup_planarity_mean_mm"]):
            row.fail("no_ring_depth")


def reference_features(
    pick: Pick, obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
) -> FeatureRow:
    """Every expert feature of ``pick``, each window read and fitted for this pick alone."""
    row = FeatureRow(pick)
    approach = unit_approach(pick.approach)
    row.update(
        {
            "picker_score": pick.score,
            "approach_angle_deg": float(angle_deg(approach[None], OPTICAL_AXIS)[0]),
            "wrist_rotation_rad": pick.wrist_rotation,
            "gripper_cups": float(pick.gripper_cups),
            "active_cups": float(active_cup_indices(pick).size),
        }
    )
    if obs is None or ctx is None:
        row.fail("missing_scene")
        return row
    for problem in obs.problems:
        row.fail(problem)
    intr = obs.intrinsics
    if intr is None:
        row.fail("missing_intrinsics")
        return row
    depth, instances = obs.depth_mm, obs.instances
    if depth is None:
        row.fail("missing_depth")
    if instances is None:
        row.fail("missing_instances")
    target = pick.target_instance_id
    row.update(item.class_features(obs, target))
    if target not in obs.segment_class:
        row.fail("unknown_segment")
    row.update({"floor_depth_m": ctx.floor_mm / 1000.0, "item_count": float(ctx.item_count)})

    region = ctx.target_region(target)
    if instances is not None and region is None:
        row.fail("empty_segment")
    pick = _with_pick_depth(pick, depth, intr)
    if region is not None and instances is not None:
        # What depends on the target alone is computed once per target of the scene: a scene's
        # candidates (pickeval.features.candidates) share their targets.
        shape = ctx.once("ref-shape", target, lambda: item.segment_shape(region))
        row.update(item.shape_features(shape, pick, intr))
        if depth is not None:
            row.update(
                ctx.once(
                    "ref-segment", target, lambda: _segment_features(region, instances, ctx, target, config)
                )
            )
            if math.isnan(row.values["segment_height_m"]):
                row.fail("no_depth_on_segment")

    if not (0 <= pick.pixel_u < intr.width and 0 <= pick.pixel_v < intr.height):
        row.fail("pick_outside_image")
        return row
    if not pick.z > 0:
        row.fail("invalid_pick_depth")
        return row
    if instances is not None:
        row.update({"neighbours_in_radius": neighbours_in_radius(instances, pick, intr, config)})
    if depth is not None:
        row.update(surface_features(depth, instances, pick, intr, config))
        if region is not None and math.isnan(row.values["surface_normal_angle_deg"]):
            row.fail("no_surface_at_pick")
        row.update(_placement(pick, ctx, intr))
    _cup_features(row, pick, depth, instances, intr, config)
    return row


def _segment_features(
    region: TargetRegion, instances: np.ndarray, ctx: SceneContext, target: int, config: FeatureConfig
) -> dict[str, float]:
    return {
        **height_features(region, ctx, target),
        "occlusion_share": item.occlusion_share(region, instances, ctx, target, config),
    }
