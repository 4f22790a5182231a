"""Rows of the ``crops`` table: one per pick, crop variant and crop setting, blobs encoded losslessly.

Columns: ``pick_id``, ``scene_id``, ``source_id`` (of the picks row), ``crop_set_version``; ``variant``
(``local``: the target's window, ``global``: the whole scene letterboxed to a square, for the
ablation, ``native``: the camera's own pixels around the pick point, not resampled, see
:func:`pickeval.features.crops.native_window`); ``crop_size``; ``padding_px``
(``0`` for global and native rows, where it does not apply); the window at native resolution (``window_x0``,
``window_y0``, ``window_side``; see :mod:`pickeval.features.crops` for the mapping); ``floor_depth_mm``
(for :func:`pickeval.features.depth.normalise_depth`); the blobs ``rgb``, ``depth``, ``semantic``,
``pick_location`` (decode with :func:`pickeval.schemas.images.decode_image`); ``crop_reason``: why
blobs are null (e.g. ``missing_rgb``), or null. :func:`decode_crop_row` turns a row into arrays.
A data loader selects rows by ``variant``, ``crop_size`` and ``padding_px``; a row is unique per
``(pick_id, crop_set_version, variant, crop_size, padding_px)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from pickeval.features import cups
from pickeval.features.crops import (
    CROP_SET_VERSION,
    CropSet,
    CropWindow,
    NativeSample,
    global_window,
    make_crops,
    native_window,
    square_window,
)
from pickeval.features.target import locate_target
from pickeval.schemas.images import decode_image, encode_image
from pickeval.schemas.lake import PARTITION_COLUMNS, with_format_version

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick, SceneContext, SceneObservation

CROP_SET_VERSION_KEY = b"pickeval.crop_set_version"
MODALITIES: tuple[str, ...] = ("rgb", "depth", "semantic", "pick_location")
LOCAL, GLOBAL, NATIVE = "local", "global", "native"
VARIANTS: tuple[str, ...] = (LOCAL, GLOBAL, NATIVE)
KEY_COLUMNS: tuple[str, ...] = ("pick_id", "crop_set_version", "variant", "crop_size", "padding_px")

CROPS_FILE_SCHEMA: pa.Schema = pa.schema(
    [
        pa.field("pick_id", pa.string(), nullable=False),
        pa.field("scene_id", pa.string(), nullable=False),
        # The source of the picks row the crops were cut for: a changed source makes them stale.
        pa.field("source_id", pa.string()),
        pa.field("crop_set_version", pa.int32(), nullable=False),
        pa.field("variant", pa.string(), nullable=False),
        pa.field("crop_size", pa.int32(), nullable=False),
        pa.field("padding_px", pa.int32(), nullable=False),
        pa.field("window_x0", pa.int32()),
        pa.field("window_y0", pa.int32()),
        pa.field("window_side", pa.int32()),
        pa.field("floor_depth_mm", pa.float32()),
        *(pa.field(name, pa.binary()) for name in MODALITIES),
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


def decode_crop_row(row: Mapping[str, Any]) -> CropSet | None:
    """The arrays of one ``crops`` row (as ``Table.to_pylist`` gives it); ``None`` when the row has no
    crops (see its ``crop_reason``). RGB or depth are ``None`` where the scene lacked them."""
    if row.get("window_side") is None or row.get("semantic") is None:
        return None

    def image(name: str) -> np.ndarray | None:
        blob = row.get(name)
        return decode_image(blob) if blob is not None else None

    semantic, pick_location = image("semantic"), image("pick_location")
    assert semantic is not None and pick_location is not None
    return CropSet(
        window=CropWindow(int(row["window_x0"]), int(row["window_y0"]), int(row["window_side"])),
        rgb=image("rgb"),
        depth=image("depth"),
        semantic=semantic,
        pick_location=pick_location,
    )


def crop_key(variant: str, config: FeatureConfig) -> tuple[int, str, int, int]:
    """``(crop_set_version, variant, crop_size, padding_px)`` of the rows ``config`` writes."""
    padding = config.padding_px if variant == LOCAL else 0
    return (CROP_SET_VERSION, variant, config.crop_size, padding)


def wanted_variants(config: FeatureConfig) -> tuple[str, ...]:
    if not config.compute_crops:
        return ()
    return (LOCAL, *((GLOBAL,) if config.global_view else ()), *((NATIVE,) if config.native_view else ()))


@dataclass(frozen=True)
class CropRow:
    pick_id: str
    scene_id: str
    variant: str
    window: CropWindow | None
    blobs: dict[str, bytes | None]
    floor_depth_mm: float
    reason: str | None
    source_id: str = ""


def native_sample(pick: Pick, obs: SceneObservation, ctx: SceneContext | None = None) -> NativeSample | str:
    """The pick's native inputs, or the reason why it cannot be cropped (``ctx`` shares the located
    target with the features)."""
    if obs.intrinsics is None:
        return "missing_intrinsics"
    if obs.instances is None:
        return "missing_instances"
    target = pick.target_instance_id
    region = ctx.target_region(target) if ctx is not None else locate_target(obs.instances, target)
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
        class_lut=obs.class_lut,
        target_box=(region.x0, region.y0, region.x1, region.y1),
        pick_uv=(pick.pixel_u, pick.pixel_v),
        cups_uv=cups_uv,
        cup_radius_px=radius_px,
    )


def crop_rows(
    pick: Pick,
    obs: SceneObservation | None,
    ctx: SceneContext | None,
    variants: Sequence[str],
    config: FeatureConfig,
) -> list[CropRow]:
    """The crops of one pick, one row per variant; null blobs and a reason where it cannot be cropped."""
    nan = float("nan")
    if obs is None or ctx is None:
        return [
            CropRow(pick.pick_id, pick.scene_id, v, None, {}, nan, "missing_scene", pick.source_id)
            for v in variants
        ]
    sample = native_sample(pick, obs, ctx)
    if isinstance(sample, str):
        return [
            CropRow(pick.pick_id, pick.scene_id, v, None, {}, ctx.floor_mm, sample, pick.source_id)
            for v in variants
        ]
    reasons = list(obs.problems)
    reasons += [
        f"missing_{name}" for name, image in (("rgb", obs.rgb), ("depth", obs.depth_mm)) if image is None
    ]
    rows = []
    for variant in variants:
        if variant == LOCAL:
            window = square_window(sample.target_box, padding_px=config.padding_px)
        elif variant == NATIVE:
            window = native_window(sample.pick_uv, config.crop_size)
        else:
            height, width = sample.instances.shape
            window = global_window(width, height)
        crops = make_crops(
            sample,
            window,
            config.crop_size,
            pick_square_px=config.pick_square_px,
            draw_cups=config.pick_image_cups,
        )
        blobs = {}
        for name in MODALITIES:
            array = getattr(crops, name)
            blobs[name] = encode_image(array, codec=config.codec) if array is not None else None
        rows.append(
            CropRow(
                pick.pick_id,
                pick.scene_id,
                variant,
                window,
                blobs,
                ctx.floor_mm,
                ";".join(reasons) or None,
                pick.source_id,
            )
        )
    return rows


def crops_table(rows: Sequence[CropRow], config: FeatureConfig) -> pa.Table:
    """The rows as a table of the ``crops`` file schema."""
    columns: dict[str, list[Any]] = {name: [] for name in CROPS_FILE_SCHEMA.names if name not in MODALITIES}
    for row in rows:
        version, variant, size, padding = crop_key(row.variant, config)
        values = {
            "pick_id": row.pick_id,
            "scene_id": row.scene_id,
            "source_id": row.source_id or None,
            "crop_set_version": version,
            "variant": variant,
            "crop_size": size,
            "padding_px": padding,
            "window_x0": row.window.x0 if row.window else None,
            "window_y0": row.window.y0 if row.window else None,
            "window_side": row.window.side if row.window else None,
            "floor_depth_mm": row.floor_depth_mm,
            "crop_reason": row.reason,
        }
        for name, value in values.items():
            columns[name].append(value)
    arrays = [
        binary_column([row.blobs.get(name) for row in rows])
        if name in MODALITIES
        else pa.array(columns[name], CROPS_FILE_SCHEMA.field(name).type)
        for name in CROPS_FILE_SCHEMA.names
    ]
    return pa.Table.from_arrays(arrays, schema=CROPS_FILE_SCHEMA)


def binary_column(values: Sequence[bytes | None]) -> pa.Array:
    """A ``binary`` array of ``values`` (``None`` is null), built on one joined buffer.

    pyarrow's builder copies value by value into a buffer it regrows; for blobs of ~100 kB one join
    and an offsets array are about twice as fast.
    """
    lengths = np.fromiter((0 if v is None else len(v) for v in values), np.int64, len(values))
    offsets = np.zeros(len(values) + 1, dtype=np.int64)
    np.cumsum(lengths, out=offsets[1:])
    if offsets[-1] > np.iinfo(np.int32).max:  # beyond 32-bit offsets: let pyarrow say so
        return pa.array(values, pa.binary())
    valid = np.fromiter((v is not None for v in values), bool, len(values))
    nulls = len(values) - int(np.count_nonzero(valid))
    bitmap = pa.py_buffer(np.packbits(valid, bitorder="little")) if nulls else None
    data = pa.py_buffer(b"".join(v for v in values if v is not None))
    return pa.Array.from_buffers(
        pa.binary(), len(values), [bitmap, pa.py_buffer(offsets.astype(np.int32)), data], null_count=nulls
    )
