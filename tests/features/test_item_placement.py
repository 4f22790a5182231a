"""Item shape, height, occlusion, neighbours and tote-wall features on hand-built scenes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pickeval.features.registry import FEATURE_NAMES

from ._scenes import (
    FLOOR_MM,
    HEIGHT,
    RIM_PX,
    WIDTH,
    SceneBuilder,
    adjacent_boxes,
    features_of,
    flat_box,
    stacked_boxes,
)


def test_flat_box_item_features() -> None:
    v = features_of(flat_box()).values
    assert v["segment_area_px"] == 120 * 80
    assert (v["bbox_width_px"], v["bbox_height_px"]) == (120, 80)
    assert v["aspect_ratio"] == pytest.approx(1.5)
    assert v["solidity"] == pytest.approx(1.0)
    assert v["segment_components"] == 1
    assert v["semantic_class"] == 0
    assert v["segment_confidence"] == pytest.approx(0.9)
    assert v["segment_valid_depth_share"] == pytest.approx(1.0)
    # 120 x 80 px at 0.9 m and fx = 600: 18 cm x 12 cm.
    assert v["segment_area_cm2"] == pytest.approx(18.0 * 12.0, rel=1e-3)
    assert v["centroid_distance_px"] == pytest.approx(0.0, abs=1e-6)


def test_every_feature_is_computed_on_a_complete_scene() -> None:
    row = features_of(flat_box())
    assert row.nan_reason is None
    missing = [name for name in FEATURE_NAMES if not math.isfinite(row.values[name])]
    assert missing == []


def test_heights_floor_and_tote_wall() -> None:
    v = features_of(flat_box()).values
    assert v["floor_depth_m"] == pytest.approx(FLOOR_MM / 1000.0)
    assert v["pick_height_m"] == pytest.approx(0.1, abs=1e-3)
    assert v["segment_height_m"] == pytest.approx(0.1, abs=1e-3)
    # The rim covers RIM_PX px at each border; the nearest wall to (305.5, 255.5) is the bottom one.
    nearest = min(255.5 - RIM_PX, HEIGHT - RIM_PX - 1 - 255.5, 305.5 - RIM_PX, WIDTH - RIM_PX - 1 - 305.5)
    assert v["wall_distance_px"] == pytest.approx(nearest, abs=3.0)
    assert v["wall_distance_m"] == pytest.approx(v["wall_distance_px"] * 0.9 / 600.0, rel=1e-3)


def test_wall_distance_shrinks_near_the_wall() -> None:
    spec = SceneBuilder("near_wall", 10).box(1, 20, 200, 80, 260, height_mm=50).pick(1, 40.0, 230.0).build()
    assert features_of(spec).values["wall_distance_px"] == pytest.approx(40.0 - RIM_PX, abs=3.0)


def test_box_under_another_is_occluded() -> None:
    spec = stacked_boxes()
    under, top = features_of(spec, 0).values, features_of(spec, 1).values
    assert under["occlusion_share"] > 0.15
    assert top["occlusion_share"] == 0.0
    assert (under["height_rank"], top["height_rank"]) == (2, 1)
    assert (under["height_rank_norm"], top["height_rank_norm"]) == (1.0, 0.0)
    assert under["item_count"] == top["item_count"] == 2
    # The visible part of the lower box is an L: 160 x 120 minus the 60 x 60 under box 2.
    assert under["segment_area_px"] == 160 * 120 - 60 * 60
    assert under["solidity"] < 0.9
    assert top["solidity"] == pytest.approx(1.0)


def test_lower_neighbour_does_not_occlude() -> None:
    # Box 2 of adjacent_boxes is higher than box 1: it occludes box 1's right side, not the reverse.
    spec = adjacent_boxes()
    spec.picks[0].target = 2
    spec.picks[0].u = 350.0
    v = features_of(spec).values
    assert v["occlusion_share"] == 0.0
    assert features_of(adjacent_boxes()).values["occlusion_share"] > 0.15


def test_neighbours_within_radius() -> None:
    assert features_of(flat_box()).values["neighbours_in_radius"] == 0
    assert features_of(adjacent_boxes()).values["neighbours_in_radius"] == 1


def test_missing_depth_on_part_of_the_segment_lowers_the_valid_share() -> None:
    spec = flat_box()
    spec.depth[216:296, 246:306] = 0  # the left half of the box reads no depth (transparent)
    v = features_of(spec).values
    assert v["segment_valid_depth_share"] == pytest.approx(0.5)
    assert v["segment_area_px"] == 120 * 80  # the segmentation still sees the whole item


def test_split_segment_counts_components() -> None:
    spec = flat_box()
    spec.instances[216:296, 300:310] = 0  # a gap splits the box in two
    assert features_of(spec).values["segment_components"] == 2


def test_centroid_distance_is_normalised_by_equivalent_radius() -> None:
    spec = flat_box()
    spec.picks[0].u = 335.5  # 30 px right of the centre
    v = features_of(spec).values
    assert v["centroid_distance_px"] == pytest.approx(30.0)
    assert v["centroid_distance_norm"] == pytest.approx(30.0 / np.sqrt(9600 / np.pi))
