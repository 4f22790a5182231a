"""Depth conventions: units, heights, the model's depth normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.features.depth import depth_to_mm, height_m, normalise_depth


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
