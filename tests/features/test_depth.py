"""Depth conventions: floor and tote estimates, the model's depth normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.features.depth import (
    depth_to_mm,
    estimate_floor_mm,
    estimate_tote_rect,
    height_m,
    normalise_depth,
)

from ._scenes import FLOOR_MM, RIM_PX, flat_box


def test_floor_survives_clutter_and_holes() -> None:
    spec = flat_box()
    depth = spec.depth.copy()
    depth[100:400, 100:500] = 800  # items cover most of the floor
    depth[::7, ::5] = 0  # holes
    assert estimate_floor_mm(depth, percentile=98) == FLOOR_MM
    assert np.isnan(estimate_floor_mm(np.zeros_like(depth), percentile=98))


def test_tote_rect_from_the_floor_and_the_items() -> None:
    spec = flat_box()
    rect = estimate_tote_rect(spec.depth, spec.instances, FLOOR_MM, tolerance_mm=15)
    assert rect.from_floor
    height, width = spec.depth.shape
    assert rect.u0 == pytest.approx(RIM_PX, abs=3) and rect.v0 == pytest.approx(RIM_PX, abs=3)
    assert rect.u1 == pytest.approx(width - RIM_PX - 1, abs=3)
    assert rect.v1 == pytest.approx(height - RIM_PX - 1, abs=3)
    # Without a floor in sight the image frame stands in for the walls.
    frame = estimate_tote_rect(np.full_like(spec.depth, 500), None, FLOOR_MM, tolerance_mm=15)
    assert not frame.from_floor and (frame.u0, frame.v1) == (0.0, height - 1.0)


def test_heights_and_units() -> None:
    depth = np.array([[1000, 900, 0]], np.uint16)
    heights = height_m(depth, 1000.0)
    assert heights[0, :2] == pytest.approx([0.0, 0.1])
    assert np.isnan(heights[0, 2])
    metres = np.array([[0.9, np.nan]], np.float32)
    assert depth_to_mm(metres).tolist() == [[900, 0]]
    with pytest.raises(ValueError, match="uint16 millimetres or float32 metres"):
        depth_to_mm(np.zeros((2, 2), np.int32))


def test_normalise_depth_separates_floor_from_unknown() -> None:
    depth = np.array([[1000, 800, 0, 300]], np.uint16)
    values, valid = normalise_depth(depth, 1000.0, max_height_m=0.4)
    assert values.dtype == np.float32 and valid.dtype == np.float32
    assert values[0].tolist() == pytest.approx([0.0, 0.5, 0.0, 1.0])  # 0.7 m clips to 1
    assert valid.tolist() == [[1.0, 1.0, 0.0, 1.0]]
    with pytest.raises(ValueError, match="max_height_m"):
        normalise_depth(depth, 1000.0, max_height_m=0.0)
