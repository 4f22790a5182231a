"""Crop geometry: padding, squareness, one window for all modalities, the pick-location square."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import numpy as np
import pyarrow.parquet as pq
import pytest

from pickeval.features.config import FeatureConfig
from pickeval.features.crop_table import GLOBAL, LOCAL, crop_rows, native_sample
from pickeval.features.crops import (
    CUP_VALUE,
    PICK_VALUE,
    CropWindow,
    NativeSample,
    crop_nearest,
    global_window,
    make_crops,
    square_window,
)
from pickeval.features.pipeline import compute_features
from pickeval.features.scene import SceneContext
from pickeval.schemas.images import decode_image

from ._scenes import HEIGHT, WIDTH, SceneSpec, adjacent_boxes, flat_box, observation, pick, write_lake

if TYPE_CHECKING:
    from pathlib import Path


def _sample(spec: SceneSpec | None = None) -> NativeSample:
    spec = spec or flat_box()
    sample = native_sample(pick(spec), observation(spec))
    assert not isinstance(sample, str)
    return sample


def test_window_is_the_padded_box_made_square() -> None:
    window = square_window((246, 216, 366, 296), padding_px=50)
    assert window.side == 120 + 2 * 50  # the longer side plus padding on both ends
    assert window.contains((246, 216, 366, 296))
    # Centred on the box: equal margins left and right, and top and bottom.
    assert window.x0 == 246 - 50
    assert window.y0 == 216 - 20 - 50


def test_window_maps_back_and_forth() -> None:
    window = CropWindow(x0=-30, y0=40, side=333)
    u, v = 123.25, 87.5
    cu, cv = window.to_crop(u, v, 224)
    assert window.to_native(cu, cv, 224) == pytest.approx((u, v))
    # The window's corners map to the crop's outer pixel edges.
    assert window.to_crop(-30 - 0.5, 40 - 0.5, 224) == pytest.approx((-0.5, -0.5))


@pytest.mark.parametrize("crop_size", [96, 224])
def test_pick_square_is_at_the_pick_after_cropping_and_resizing(crop_size: int) -> None:
    sample = _sample(adjacent_boxes())  # pick off the box centre, at (296, 250)
    window = square_window(sample.target_box, padding_px=50)
    crops = make_crops(sample, window, crop_size, pick_square_px=5, draw_cups=False)
    rows, cols = np.nonzero(crops.pick_location == PICK_VALUE)
    assert rows.size == 25
    centre = window.to_native(cols.mean(), rows.mean(), crop_size)
    assert centre == pytest.approx(sample.pick_uv, abs=0.5 * window.side / crop_size + 1e-6)
    # The same window cuts the depth and semantic maps: under the square's centre lies the target.
    r, c = round(rows.mean()), round(cols.mean())
    assert crops.depth is not None
    assert crops.depth[r, c] == 900
    assert crops.semantic[r, c] == 1  # class 0 (box) + 1


def test_all_modalities_share_the_window() -> None:
    sample = _sample(adjacent_boxes())
    window = square_window(sample.target_box, padding_px=50)
    crops = make_crops(sample, window, 128, pick_square_px=3, draw_cups=False)
    assert crops.rgb is not None and crops.depth is not None
    assert crops.rgb.shape == (128, 128, 3)
    assert crops.depth.shape == crops.semantic.shape == crops.pick_location.shape == (128, 128)
    ids = crop_nearest(sample.instances, window, 128)
    # Semantic map = instance ids through the class table; depth jumps exactly where the ids do.
    assert np.array_equal(crops.semantic, sample.class_lut[ids])
    assert set(np.unique(crops.semantic)) == {0, 1, 6}  # background, box, book (class 5 + 1)
    on_box2 = ids == 2
    assert np.all(crops.depth[on_box2] == 880)
    # Deep inside each box, the RGB crop shows that box's colour.
    assert sample.rgb is not None
    for u, v in ((330, 250), (240, 250)):
        cu, cv = window.to_crop(u, v, 128)
        assert np.array_equal(crops.rgb[round(cv), round(cu)], sample.rgb[v, u])
    assert not np.array_equal(sample.rgb[250, 330], sample.rgb[250, 240])


def test_window_beyond_the_image_reads_zero() -> None:
    sample = _sample()
    window = CropWindow(x0=WIDTH - 60, y0=-40, side=120)
    crops = make_crops(sample, window, 120, pick_square_px=1, draw_cups=False)
    assert crops.depth is not None and crops.rgb is not None
    assert np.all(crops.depth[:40] == 0) and np.all(crops.depth[:, 60:] == 0)
    assert np.all(crops.rgb[:, 60:] == 0)
    assert np.all(crops.depth[40:, :60] > 0)  # the rim of the tote, inside the image


def test_global_window_letterboxes_the_scene() -> None:
    window = global_window(WIDTH, HEIGHT)
    assert (window.x0, window.y0, window.side) == (0, -50, 612)
    crops = make_crops(_sample(), window, 96, pick_square_px=3, draw_cups=False)
    assert crops.depth is not None
    bands = round(50 * 96 / 612)
    assert np.all(crops.depth[: bands - 1] == 0) and np.all(crops.depth[-(bands - 1) :] == 0)
    assert np.all(crops.depth[bands + 1 : -(bands + 1)] > 0)


def test_cup_footprints_in_the_pick_image() -> None:
    sample = _sample()
    window = square_window(sample.target_box, padding_px=50)
    crops = make_crops(sample, window, 224, pick_square_px=5, draw_cups=True)
    assert sample.cups_uv is not None
    for u, v in zip(*sample.cups_uv, strict=True):
        cu, cv = window.to_crop(float(u), float(v), 224)
        assert crops.pick_location[round(cv), round(cu)] == CUP_VALUE


def test_crop_rows_are_lossless_blobs_with_their_window() -> None:
    spec = flat_box()
    config = FeatureConfig(crop_size=96)
    obs = observation(spec)
    rows = crop_rows(pick(spec), obs, SceneContext.from_observation(obs, config), (LOCAL, GLOBAL), config)
    assert [r.variant for r in rows] == [LOCAL, GLOBAL]
    local = rows[0]
    assert local.reason is None
    assert local.window == square_window((246, 216, 366, 296), padding_px=50)
    depth = decode_image(local.blobs["depth"])  # type: ignore[arg-type]
    assert depth.dtype == np.uint16 and depth.shape == (96, 96)
    assert np.array_equal(depth, crop_nearest(spec.depth, local.window, 96))
    assert local.floor_depth_mm == pytest.approx(1000.0)
    assert rows[1].window == global_window(WIDTH, HEIGHT)


def test_crop_rows_record_why_they_are_empty() -> None:
    spec = flat_box()
    spec.picks[0].target = 5  # not in the instance image
    config = FeatureConfig(crop_size=96)
    obs = observation(spec)
    (row,) = crop_rows(pick(spec), obs, SceneContext.from_observation(obs, config), (LOCAL,), config)
    assert row.reason == "empty_segment"
    assert row.blobs == {} and row.window is None


@pytest.mark.parametrize("with_cups", [False, True])
def test_pick_location_forms_through_the_pipeline(tmp_path: Path, with_cups: bool) -> None:
    # The default is the paper's form: one channel, a square at the pick point and nothing else; the
    # cup-footprint form (an option, for the ablation) adds the active cups, and the files say which.
    config = FeatureConfig(crop_size=96, pick_square_px=5, pick_image_cups=with_cups)
    if not with_cups:
        assert FeatureConfig().pick_image_cups is False
    lake = write_lake(tmp_path / "lake", [flat_box()])
    compute_features(lake, config)
    (path,) = (lake / "crops").rglob("*.parquet")
    (row,) = pq.read_table(path).to_pylist()
    image = decode_image(row["pick_location"])
    assert image.ndim == 2 and image.dtype == np.uint8
    values = set(np.unique(image).tolist())
    assert values == ({0, PICK_VALUE, CUP_VALUE} if with_cups else {0, PICK_VALUE})
    assert np.count_nonzero(image == PICK_VALUE) == 5 * 5
    params = json.loads(pq.read_schema(path).metadata[b"pickeval.crop_params"])
    assert params["pick_image_cups"] is with_cups
