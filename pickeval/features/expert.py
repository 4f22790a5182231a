"""Expert features of one pick from its scene's observation: the rows of the ``features`` table.

Each feature group needs certain inputs; when one is missing the group's features stay ``NaN`` and a
reason is recorded (``nan_reason``, semicolon-separated), the rest is still computed:

| reason | meaning | features left NaN |
|---|---|---|
| ``missing_scene`` | no ``scenes`` row or no ``scene_images`` row for the pick's scene | all but picker |
| ``missing_intrinsics`` | the scenes row lacks fx/fy/cx/cy | all but picker |
| ``missing_depth`` | the scene has no depth image | cup ring, surface, heights, occlusion, wall |
| ``missing_instances`` | the scene has no instance image | cup shares, item, placement |
| ``bad_image:<field>`` | a blob could not be decoded, or its shape disagrees | as missing |
| ``empty_segment`` | the target instance has no pixel in the instance image | item, placement, surface |
| ``unknown_segment`` | the segments table has no row for the target | semantic class, confidence |
| ``invalid_pick_depth`` | neither the pick's z nor the depth at its pixel is positive | cups, surface |
| ``pick_outside_image`` | the pick pixel lies outside the image | all but picker and item |
| ``no_active_cups`` | ``cup_mask`` activates no cup (or no cup geometry was logged) | cup shares, ring |
| ``no_depth_on_segment`` | no pixel of the target has valid depth (transparent, dark) | heights, occlusion |
| ``no_surface_at_pick`` | too few target pixels with valid depth around the pick point | normal, curvature |
| ``no_ring_depth`` | no cup ring has enough valid depth for a plane | cup planarity and tilt |
| ``error:<exception>`` | the computation failed in an unforeseen way (a bug to report) | all |
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pickeval.features import cups, item, registry, surface
from pickeval.features.geometry import OPTICAL_AXIS, angle_deg, unit_approach
from pickeval.features.registry import FEATURE_NAMES
from pickeval.features.stats import median

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick, SceneContext, SceneObservation
    from pickeval.features.target import TargetRegion
    from pickeval.schemas.camera import Intrinsics

NAN = float("nan")


class FeatureRow:
    """Feature values of one pick being assembled, with the reasons for what stays NaN."""

    def __init__(self, pick: Pick) -> None:
        self.pick = pick
        self.values: dict[str, float] = dict.fromkeys(FEATURE_NAMES, NAN)
        self.reasons: list[str] = []

    def update(self, values: dict[str, float]) -> None:
        self.values.update(values)

    def fail(self, reason: str) -> None:
        if reason not in self.reasons:
            self.reasons.append(reason)

    @property
    def nan_reason(self) -> str | None:
        return ";".join(self.reasons) if self.reasons else None


def pick_features(
    pick: Pick, obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
) -> FeatureRow:
    """Every expert feature of ``pick``; never raises on bad inputs (see the module docstring)."""
    row = FeatureRow(pick)
    approach = unit_approach(pick.approach)
    row.update(
        {
            "picker_score": pick.score,
            "approach_angle_deg": float(angle_deg(approach[None], OPTICAL_AXIS)[0]),
            "wrist_rotation_rad": pick.wrist_rotation,
            "gripper_cups": float(pick.gripper_cups),
            "active_cups": float(cups.active_cup_indices(pick).size),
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
        shape = ctx.once("shape", target, lambda: item.segment_shape(region))
        row.update(item.shape_features(shape, pick, intr))
        if depth is not None:
            row.update(
                ctx.once("segment", target, lambda: _segment_features(region, instances, ctx, target, config))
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
        row.update({"neighbours_in_radius": item.neighbours_in_radius(instances, pick, intr, config)})
    if depth is not None:
        row.update(surface.surface_features(depth, instances, pick, intr, config))
        if region is not None and math.isnan(row.values["surface_normal_angle_deg"]):
            row.fail("no_surface_at_pick")
        row.update(_placement(pick, ctx, intr))
    _cup_features(row, pick, depth, instances, intr, config)
    return row


def _segment_features(
    region: TargetRegion, instances: np.ndarray, ctx: SceneContext, target: int, config: FeatureConfig
) -> dict[str, float]:
    """Heights and occlusion of the target segment: the same for every pick on it."""
    return {
        **item.height_features(region, ctx, target),
        "occlusion_share": item.occlusion_share(region, instances, ctx, target, config),
    }


def _with_pick_depth(pick: Pick, depth: np.ndarray | None, intr: Intrinsics) -> Pick:
    """The pick with a usable z: the logged one, else the median valid depth around its pixel."""
    if np.isfinite(pick.z) and pick.z > 0:
        return pick
    z = NAN
    if depth is not None and 0 <= pick.pixel_u < intr.width and 0 <= pick.pixel_v < intr.height:
        cu, cv = round(pick.pixel_u), round(pick.pixel_v)
        window = depth[max(cv - 1, 0) : cv + 2, max(cu - 1, 0) : cu + 2]
        valid = window[window > 0]
        if valid.size:
            z = median(valid) / 1000.0
    return replace(pick, z=z)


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
    u, v, radius_px = cups.cup_centres(pick, pick.z, intr)
    if u.size == 0 or not radius_px > 0:
        row.fail("no_active_cups")
        return
    if instances is not None:
        row.update(cups.footprint_features(instances, u, v, radius_px, pick.target_instance_id, config))
    if depth is not None:
        row.update(cups.ring_features(depth, u, v, radius_px, pick.approach, intr, config))
        if math.isnan(row.values["cup_planarity_mean_mm"]):
            row.fail("no_ring_depth")


def features_table(rows: Sequence[FeatureRow]) -> pa.Table:
    """The rows as a table of the ``features`` file schema, columns in registry order."""
    columns: dict[str, pa.Array] = {
        "pick_id": pa.array([r.pick.pick_id for r in rows], pa.string()),
        "scene_id": pa.array([r.pick.scene_id for r in rows], pa.string()),
        "source_id": pa.array([r.pick.source_id or None for r in rows], pa.string()),
        "feature_set_version": pa.array([registry.FEATURE_SET_VERSION] * len(rows), pa.int32()),
        "nan_reason": pa.array([r.nan_reason for r in rows], pa.string()),
    }
    matrix = np.array([[r.values[name] for name in FEATURE_NAMES] for r in rows], dtype=np.float32)
    matrix = matrix.reshape(len(rows), len(FEATURE_NAMES))
    for j, name in enumerate(FEATURE_NAMES):
        columns[name] = pa.array(matrix[:, j], pa.float32())
    return pa.Table.from_pydict(columns, schema=registry.features_file_schema())
