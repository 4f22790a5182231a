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
from pickeval.features.depth import height_m
from pickeval.features.geometry import unit_approach, windows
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
    return scene_features([pick], obs, ctx, config)[0]


def scene_features(
    picks: Sequence[Pick], obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
) -> list[FeatureRow]:
    """Every expert feature of each of ``picks``, picks of the scene of ``obs``.

    What is the pick's own alone (its target's shape, class, heights) is assembled pick by pick,
    shared per target through ``ctx``; what reads windows of the images around the pick point
    (neighbours, surface, placement, cup footprints and rings) is computed for all picks at once. A
    pick's values never depend on the other picks: `pick_features` (one pick) and the scene's
    candidates (`pickeval.features.candidates`) give a pick the same features, bit for bit."""
    rows: list[FeatureRow] = []
    located: list[tuple[FeatureRow, Pick, bool]] = []  # picks that reach the window features
    for pick in picks:
        row, ready, on_region = _pick_row(pick, obs, ctx, config)
        rows.append(row)
        if ready is not None:
            located.append((row, ready, on_region))
    if located:
        assert obs is not None and ctx is not None and obs.intrinsics is not None
        _window_features(located, obs, ctx, obs.intrinsics, config)
    return rows


def _pick_row(
    pick: Pick, obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
) -> tuple[FeatureRow, Pick | None, bool]:
    """The pick's row as far as it goes without windows of the images, the pick with a usable depth
    if it goes on to them (else None), and whether its target segment was found."""
    row = FeatureRow(pick)
    row.update(
        {
            "picker_score": pick.score,
            "approach_angle_deg": _axis_angle_deg(pick.approach),
            "wrist_rotation_rad": pick.wrist_rotation,
            "gripper_cups": float(pick.gripper_cups),
            "active_cups": float(cups.active_cup_indices(pick).size),
        }
    )
    if obs is None or ctx is None:
        row.fail("missing_scene")
        return row, None, False
    for problem in obs.problems:
        row.fail(problem)
    intr = obs.intrinsics
    if intr is None:
        row.fail("missing_intrinsics")
        return row, None, False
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
        return row, None, False
    if not pick.z > 0:
        row.fail("invalid_pick_depth")
        return row, None, False
    return row, pick, region is not None


def _axis_angle_deg(approach: tuple[float, float, float]) -> float:
    """Angle between the approach and the optical axis, as `angle_deg` measures it, in plain floats
    (numpy's per-call cost on one vector is most of a pick's own work)."""
    _, _, z = unit_approach(approach)
    return math.degrees(math.acos(min(abs(z), 1.0)))


def _window_features(
    located: list[tuple[FeatureRow, Pick, bool]],
    obs: SceneObservation,
    ctx: SceneContext,
    intr: Intrinsics,
    config: FeatureConfig,
) -> None:
    """Neighbours, surface, placement and cup features of picks inside the image with a usable depth,
    all at once; each row gets its values, and its reasons in the order `pick_features` reaches them."""
    picks = [pick for _, pick, _ in located]
    u = np.array([p.pixel_u for p in picks], dtype=np.float64)
    v = np.array([p.pixel_v for p in picks], dtype=np.float64)
    z = np.array([p.z for p in picks], dtype=np.float64)
    # Python's round (half to even) per pick, as the pick pixel is rounded everywhere else.
    cu = np.array([round(p.pixel_u) for p in picks], dtype=np.int64)
    cv = np.array([round(p.pixel_v) for p in picks], dtype=np.int64)
    targets = np.array([p.target_instance_id for p in picks], dtype=np.int64)
    approach = np.array([unit_approach(p.approach) for p in picks], dtype=np.float64).reshape(-1, 3)
    depth, instances = obs.depth_mm, obs.instances
    columns: dict[str, np.ndarray] = {}
    if instances is not None:
        columns["neighbours_in_radius"] = item.neighbours_in_radius(
            instances, (u, v, z), targets, intr, config, top=obs.max_instance_id
        )
    if depth is not None:
        columns.update(surface.surface_features(depth, instances, (cu, cv), targets, approach, intr, config))
        columns.update(_placement(depth, ctx, (cu, cv), picks, intr))
    for i, (row, _, on_region) in enumerate(located):
        row.update({name: float(values[i]) for name, values in columns.items()})
        if depth is not None and on_region and math.isnan(row.values["surface_normal_angle_deg"]):
            row.fail("no_surface_at_pick")
    _cup_features(located, depth, instances, targets, approach, intr, config)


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


def _placement(
    depth: np.ndarray,
    ctx: SceneContext,
    pixels: tuple[np.ndarray, np.ndarray],
    picks: list[Pick],
    intr: Intrinsics,
) -> dict[str, np.ndarray]:
    """Height of each pick point above the floor (the median of the valid heights of its 3 x 3 pixels)
    and its distance to the tote wall."""
    assert ctx.tote is not None
    cu, cv = pixels
    heights = height_m(windows(depth, cu, cv, 1).reshape(len(cu), -1), ctx.floor_mm)
    # Sorted, the NaN (invalid and outside pixels) last: the median of a row's first `count` values
    # is what `median` gives its valid heights.
    ordered = np.sort(heights, axis=1)
    count = np.isfinite(heights).sum(axis=1)
    rows = np.arange(len(cu))
    upper = ordered[rows, np.minimum(count // 2, 8)]
    lower = ordered[rows, np.maximum(count // 2 - 1, 0)]
    middle = np.where(count % 2 == 1, upper, (lower + upper) / np.float32(2.0)).astype(np.float64)
    # Where the depth has a hole at the pick pixel, the picker's own z still says how high it is.
    z = np.array([p.z for p in picks], dtype=np.float64)
    pick_height = np.where(count > 0, middle, ctx.floor_mm / 1000.0 - z)
    wall_px = np.array([ctx.tote.wall_distance(p.pixel_u, p.pixel_v) for p in picks], dtype=np.float64)
    return {
        "pick_height_m": pick_height,
        "wall_distance_px": wall_px,
        "wall_distance_m": wall_px * z / intr.fx,
    }


def _cup_features(
    located: list[tuple[FeatureRow, Pick, bool]],
    depth: np.ndarray | None,
    instances: np.ndarray | None,
    targets: np.ndarray,
    approach: np.ndarray,
    intr: Intrinsics,
    config: FeatureConfig,
) -> None:
    layout, usable = cups.CupLayout.of([pick for _, pick, _ in located], intr)
    for i in sorted(set(range(len(located))) - set(usable)):
        located[i][0].fail("no_active_cups")
    if layout is None:
        return
    columns: dict[str, np.ndarray] = {}
    if instances is not None:
        columns.update(cups.footprint_features(instances, layout, targets[usable], config))
    if depth is not None:
        columns.update(cups.ring_features(depth, layout, approach[usable], intr, config))
    for k, i in enumerate(usable):
        row = located[i][0]
        row.update({name: float(values[k]) for name, values in columns.items()})
        if depth is not None and math.isnan(row.values["cup_planarity_mean_mm"]):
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
