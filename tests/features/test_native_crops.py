"""The native-resolution view: the camera's own pixels at the pick point, never resampled, masked at
the image border, written beside the local crops by the features pipeline."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pyarrow.parquet as pq

from pickeval.features.config import FeatureConfig
from pickeval.features.crop_table import LOCAL, NATIVE, crop_rows, decode_crop_row, native_sample
from pickeval.features.crops import PICK_VALUE, inside_mask, make_crops, native_window
from pickeval.features.pipeline import compute_features
from pickeval.features.scene import SceneContext

from ._scenes import HEIGHT, WIDTH, SceneBuilder, SceneSpec, flat_box, observation, pick, write_lake

if TYPE_CHECKING:
    from pathlib import Path


def _textured(spec: SceneSpec, seed: int = 0) -> SceneSpec:
    """``spec`` with noise for colours and depth: any resampling would change the pixels."""
    rng = np.random.default_rng(seed)
    spec.rgb = rng.integers(0, 256, spec.rgb.shape, dtype=np.uint8)
    spec.depth = (spec.depth.astype(np.int64) + rng.integers(-20, 20, spec.depth.shape)).astype(np.uint16)
    return spec


def _corner_box() -> SceneSpec:
    """A box in the image's top-left corner, picked 10 px from the left and 5 px from the top edge."""
    return SceneBuilder("corner", 3).box(1, 0, 0, 60, 40, height_mm=100).pick(1, 10.0, 5.0).build()


def test_native_crop_is_the_cameras_pixels_at_the_pick() -> None:
    spec = _textured(flat_box())
    sample = native_sample(pick(spec), observation(spec))
    assert not isinstance(sample, str)
    window = native_window(sample.pick_uv, 64)
    assert window.side == 64
    crops = make_crops(sample, window, 64, pick_square_px=5, draw_cups=False)
    x0, y0 = window.x0, window.y0
    assert crops.rgb is not None and crops.depth is not None
    assert np.array_equal(crops.rgb, spec.rgb[y0 : y0 + 64, x0 : x0 + 64])
    assert np.array_equal(crops.depth, spec.depth[y0 : y0 + 64, x0 : x0 + 64])
    # The pick's own pixel is the crop's centre pixel, and the pick square is drawn there.
    u, v = round(sample.pick_uv[0]), round(sample.pick_uv[1])
    assert (u - x0, v - y0) == (32, 32)
    assert crops.pick_location[32, 32] == PICK_VALUE
    assert np.all(inside_mask(window, 64, WIDTH, HEIGHT) == 1)


def test_native_crop_is_zero_and_masked_past_the_border() -> None:
    spec = _textured(_corner_box(), seed=1)
    sample = native_sample(pick(spec), observation(spec))
    assert not isinstance(sample, str)
    window = native_window(sample.pick_uv, 32)
    assert (window.x0, window.y0) == (10 - 16, 5 - 16)  # 6 columns and 11 rows outside
    crops = make_crops(sample, window, 32, pick_square_px=1, draw_cups=False)
    assert crops.rgb is not None and crops.depth is not None
    mask = inside_mask(window, 32, WIDTH, HEIGHT)
    assert np.all(mask[:11] == 0) and np.all(mask[:, :6] == 0)
    assert np.all(mask[11:, 6:] == 1)
    assert np.all(crops.rgb[mask == 0] == 0) and np.all(crops.depth[mask == 0] == 0)
    assert np.array_equal(crops.rgb[11:, 6:], spec.rgb[: 32 - 11, : 32 - 6])
    assert np.array_equal(crops.depth[11:, 6:], spec.depth[: 32 - 11, : 32 - 6])
    # The far corner of the image too: the mask follows the image's own size.
    far = native_window((WIDTH - 1.0, HEIGHT - 1.0), 32)
    far_mask = inside_mask(far, 32, WIDTH, HEIGHT)
    assert np.all(far_mask[:17, :17] == 1) and np.all(far_mask[17:] == 0) and np.all(far_mask[:, 17:] == 0)


def test_crop_rows_cut_the_native_variant_beside_the_local_one() -> None:
    spec = _textured(flat_box())
    config = FeatureConfig(crop_size=48, native_view=True)
    obs = observation(spec)
    rows = crop_rows(pick(spec), obs, SceneContext.from_observation(obs, config), (LOCAL, NATIVE), config)
    local, native = rows
    assert (local.variant, native.variant) == (LOCAL, NATIVE)
    assert local.window is not None and local.window.side > 48  # the local crop is shrunk
    assert native.window == native_window((305.5, 255.5), 48)


def test_the_pipeline_adds_native_rows_to_a_lake_that_has_local_ones(tmp_path: Path) -> None:
    spec = _textured(flat_box())
    lake = write_lake(tmp_path / "lake", [spec])
    compute_features(lake, FeatureConfig(crop_size=48))
    compute_features(lake, FeatureConfig(crop_size=48, native_view=True))  # incremental: natives only
    rows = [
        row for path in sorted((lake / "crops").rglob("*.parquet")) for row in pq.read_table(path).to_pylist()
    ]
    assert sorted(r["variant"] for r in rows) == [LOCAL, NATIVE]
    (native,) = [r for r in rows if r["variant"] == NATIVE]
    assert (native["crop_size"], native["padding_px"], native["window_side"]) == (48, 0, 48)
    crops = decode_crop_row(native)
    assert crops is not None and crops.rgb is not None
    x0, y0 = native["window_x0"], native["window_y0"]
    assert np.array_equal(crops.rgb, spec.rgb[y0 : y0 + 48, x0 : x0 + 48])
    native_files = [
        p for p in (lake / "crops").rglob("*.parquet") if NATIVE in pq.read_table(p)["variant"].to_pylist()
    ]
    (path,) = native_files
    params = json.loads(pq.read_schema(path).metadata[b"pickeval.crop_params"])
    assert params["native_view"] is True
