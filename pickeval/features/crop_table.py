"""Rows of the ``crops`` table: one per pick and crop setting, blobs encoded losslessly.

Columns: ``pick_id``, ``scene_id``, ``crop_set_version``, ``crop_size``, ``padding_px``; the local window
at native resolution (``window_x0``, ``window_y0``, ``window_side``; see :mod:`pickeval.features.crops`
for the mapping); ``floor_depth_mm`` (for :func:`pickeval.features.depth.normalise_depth`); the blobs
``rgb``, ``depth``, ``semantic``, ``pick_location`` (decode with
:func:`pickeval.schemas.images.decode_image`); the global variant's window and blobs (``global_*``,
null when ``global_view`` is off); ``crop_reason``: why blobs are null (e.g. ``missing_rgb``), or null.
A data loader selects rows by ``crop_size`` and ``padding_px``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from pickeval.features import cups, item
from pickeval.features.crops import (
    CROP_SET_VERSION,
    CropSet,
    NativeSample,
    global_window,
    make_crops,
    square_window,
)
from pickeval.schemas.images import encode_image
from pickeval.schemas.lake import PARTITION_COLUMNS, with_format_version

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick, SceneContext, SceneObservation

CROP_SET_VERSION_KEY = b"pickeval.crop_set_version"
MODALITIES: tuple[str, ...] = ("rgb", "depth", "semantic", "pick_location")

_WINDOW_FIELDS = ("window_x0", "window_y0", "window_side")
CROPS_FILE_SCHEMA: pa.Schema = pa.schema(
    [
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("crop_set_version", pa.int32(), nullable=False),
        pa.field("crop_size", pa.int32(), nullable=False),
        pa.field("padding_px", pa.int32(), nullable=False),
        *(pa.field(name, pa.int32()) for name in _WINDOW_FIELDS),
        pa.field("floor_depth_mm", pa.float32()),
        *(pa.field(name, pa.binary()) for name in MODALITIES),
        *(pa.field(f"global_{name}", pa.int32()) for name in _WINDOW_FIELDS),
        *(pa.field(f"global_{name}", pa.binary()) for name in MODALITIES),
        pa.field("crop_reason", pa.string()),
    ]
)
CROPS_FILE_SCHEMA = with_format_version(CROPS_FILE_SCHEMA).with_metadata(
    {
        **(with_format_version(pa.schema([])).metadata or {}),
        CROP_SET_VERSION_KEY: str(CROP_SET_VERSION).encode(),
    }
)
CROPS_SCHEMA: pa.Schema = pa.schema(
    [
        *CROPS_FILE_SCHEMA,
        pa.field(PARTITION_COLUMNS[0], pa.string(), nullable=False),
        pa.field(PARTITION_COLUMNS[1], pa.string()),
    ],
    metadata=CROPS_FILE_SCHEMA.metadata,
)


@dataclass(frozen=True)
class CropRow:
    pick_id: str
    scene_id: str
    values: dict[str, Any]
    reason: str | None


def native_sample(pick: Pick, obs: SceneObservation) -> NativeSample | str:
    """The pick's native inputs, or the reason why it cannot be cropped."""
    if obs.intrinsics is None:
        return "missing_intrinsics"
    if obs.instances is None:
        return "missing_instances"
    region = item.locate_target(obs.instances, pick.target_instance_id)
    if region is None:
        return "empty_segment"
    cups_uv: tuple[np.ndarray, np.ndarray] | None = None
    radius_px = 0.0
    if np.isfinite(pick.z) and pick.z > 0:
        u, v, radius_px = cups.cup_centres(pick, pick.z, obs.intrinsics)
        cups_uv = (u, v)
    return NativeSample(
        rgb=obs.rgb,
        depth_mm=obs.depth_mm,
        instances=obs.instances,
        class_lut=obs.class_lut(),
        target_box=(region.x0, region.y0, region.x1, region.y1),
        pick_uv=(pick.pixel_u, pick.pixel_v),
        cups_uv=cups_uv,
        cup_radius_px=radius_px,
    )


def _encoded(crops: CropSet, prefix: str, codec: str) -> dict[str, Any]:
    out: dict[str, Any] = {
        f"{prefix}window_x0": crops.window.x0,
        f"{prefix}window_y0": crops.window.y0,
        f"{prefix}window_side": crops.window.side,
    }
    for name in MODALITIES:
        array = getattr(crops, name)
        out[f"{prefix}{name}"] = encode_image(array, codec=codec) if array is not None else None
    return out


def crop_row(
    pick: Pick, obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
) -> CropRow:
    """The crops of one pick; null blobs and a reason when the scene cannot be cropped."""
    if obs is None or ctx is None:
        return CropRow(pick.pick_id, pick.scene_id, {}, "missing_scene")
    sample = native_sample(pick, obs)
    if isinstance(sample, str):
        return CropRow(pick.pick_id, pick.scene_id, {}, sample)
    reasons = list(obs.problems)
    reasons += [
        f"missing_{name}" for name, image in (("rgb", obs.rgb), ("depth", obs.depth_mm)) if image is None
    ]
    windows = [("", square_window(sample.target_box, padding_px=config.padding_px))]
    if config.global_view:
        height, width = sample.instances.shape
        windows.append(("global_", global_window(width, height)))
    values: dict[str, Any] = {}
    for prefix, window in windows:
        crops = make_crops(
            sample,
            window,
            config.crop_size,
            pick_square_px=config.pick_square_px,
            draw_cups=config.pick_image_cups,
        )
        values.update(_encoded(crops, prefix, config.codec))
    values["floor_depth_mm"] = ctx.floor_mm
    return CropRow(pick.pick_id, pick.scene_id, values, ";".join(reasons) or None)


def crops_table(rows: Sequence[CropRow], config: FeatureConfig) -> pa.Table:
    """The rows as a table of the ``crops`` file schema."""
    names = CROPS_FILE_SCHEMA.names
    columns: dict[str, list[Any]] = {name: [] for name in names}
    for row in rows:
        columns["pick_id"].append(row.pick_id)
        columns["scene_id"].append(row.scene_id)
        columns["crop_set_version"].append(CROP_SET_VERSION)
        columns["crop_size"].append(config.crop_size)
        columns["padding_px"].append(config.padding_px)
        columns["crop_reason"].append(row.reason)
        for name in names[5:-1]:
            columns[name].append(row.values.get(name))
    return pa.Table.from_pydict(columns, schema=CROPS_FILE_SCHEMA)
