"""Crop augmentation for training the deep model, on native-resolution data.

Per sample: the crop centre moves by a uniform integer shift in ``[-max_shift_px, max_shift_px]`` on
each axis, and the padding grows by ``k * padding_step_px`` with ``k`` uniform in
``0..max_extra_padding_px // padding_step_px``. The window is enlarged where the shift would cut the
target's bounding box, so the whole target stays in view. Every modality is cut with the same window.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from pickeval.errors import ConfigError
from pickeval.features.crops import CropSet, CropWindow, make_crops, square_window

if TYPE_CHECKING:
    import numpy as np

    from pickeval.features.crops import NativeSample


@dataclass(frozen=True)
class CropAugmentation:
    max_shift_px: int = 25
    max_extra_padding_px: int = 150
    padding_step_px: int = 50

    def __post_init__(self) -> None:
        if self.max_shift_px < 0:
            msg = f"crop augmentation: max_shift_px = {self.max_shift_px} must be zero or positive"
            raise ConfigError(msg)
        if self.padding_step_px < 1 or self.max_extra_padding_px < 0:
            msg = (
                f"crop augmentation: padding_step_px = {self.padding_step_px} must be at least 1 and "
                f"max_extra_padding_px = {self.max_extra_padding_px} zero or positive"
            )
            raise ConfigError(msg)


def augment_window(
    box: tuple[int, int, int, int],
    rng: np.random.Generator,
    *,
    padding_px: int = 50,
    augmentation: CropAugmentation | None = None,
) -> CropWindow:
    """A randomly shifted and padded square window that still holds the whole ``box``."""
    aug = augmentation or CropAugmentation()
    shift_u, shift_v = rng.integers(-aug.max_shift_px, aug.max_shift_px, size=2, endpoint=True)
    steps = aug.max_extra_padding_px // aug.padding_step_px
    extra = int(rng.integers(0, steps, endpoint=True)) * aug.padding_step_px
    bx0, by0, bx1, by1 = box
    centre = ((bx0 + bx1) / 2.0 + float(shift_u), (by0 + by1) / 2.0 + float(shift_v))
    return square_window(box, padding_px=padding_px + extra, centre=centre)


def augmented_crops(
    sample: NativeSample,
    rng: np.random.Generator,
    *,
    crop_size: int,
    padding_px: int = 50,
    pick_square_px: int = 5,
    draw_cups: bool = False,
    augmentation: CropAugmentation | None = None,
) -> CropSet:
    """Crops of every modality of ``sample`` with one random window (see :func:`augment_window`)."""
    window = augment_window(sample.target_box, rng, padding_px=padding_px, augmentation=augmentation)
    return make_crops(sample, window, crop_size, pick_square_px=pick_square_px, draw_cups=draw_cups)
