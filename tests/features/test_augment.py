"""Crop augmentation: random shift and padding, the target always in view, one window for all."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.features.augment import CropAugmentation, augment_window, augmented_crops
from pickeval.features.crop_table import native_sample
from pickeval.features.crops import PICK_VALUE, crop_nearest

from ._scenes import flat_box, observation, pick

BOX = (246, 216, 366, 296)  # the flat box: 120 x 80 px, centre (306, 256)


def test_windows_hold_the_target_and_follow_the_ranges() -> None:
    rng = np.random.default_rng(7)
    extras, shifts = set(), []
    for _ in range(400):
        window = augment_window(BOX, rng, padding_px=50)
        assert window.contains(BOX)
        extra = (window.side - (120 + 2 * 50)) / 2
        extras.add(extra)
        centre = (window.x0 + window.side / 2, window.y0 + window.side / 2)
        shifts.append((centre[0] - 306, centre[1] - 256))
    assert extras == {0, 50, 100, 150}
    shift = np.array(shifts)
    assert np.abs(shift).max() <= 25.5
    assert shift.min(axis=0).max() < -20 and shift.max(axis=0).min() > 20  # both signs, both axes


def test_window_grows_to_keep_the_target_in_view() -> None:
    rng = np.random.default_rng(3)
    strict = CropAugmentation(max_shift_px=25, max_extra_padding_px=0)
    sides = set()
    for _ in range(200):
        window = augment_window(BOX, rng, padding_px=0, augmentation=strict)
        assert window.contains(BOX)  # a shifted tight window would cut the box; it grows instead
        sides.add(window.side)
    assert min(sides) >= 120 and max(sides) > 120


def test_seeded_rng_reproduces() -> None:
    first = [augment_window(BOX, np.random.default_rng(11)) for _ in range(3)]
    again = [augment_window(BOX, np.random.default_rng(11)) for _ in range(3)]
    assert first == again
    rng = np.random.default_rng(11)
    assert len({augment_window(BOX, rng) for _ in range(20)}) > 5


def test_augmented_crops_use_one_window_for_every_modality() -> None:
    spec = flat_box()
    sample = native_sample(pick(spec), observation(spec))
    assert not isinstance(sample, str)
    crops = augmented_crops(sample, np.random.default_rng(5), crop_size=96)
    window = crops.window
    assert window.contains(sample.target_box)
    assert crops.depth is not None
    assert np.array_equal(crops.depth, crop_nearest(spec.depth, window, 96))
    assert np.array_equal(crops.semantic, sample.class_lut[crop_nearest(spec.instances, window, 96)])
    rows, cols = np.nonzero(crops.pick_location == PICK_VALUE)
    cu, cv = window.to_crop(*sample.pick_uv, 96)
    assert (cols.mean(), rows.mean()) == pytest.approx((round(cu), round(cv)))


def test_bad_augmentation_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="max_shift_px"):
        CropAugmentation(max_shift_px=-1)
    with pytest.raises(ValueError, match="padding_step_px"):
        CropAugmentation(padding_step_px=0)
