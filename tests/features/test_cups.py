"""Cup footprints and ring planarity on hand-built scenes with known answers."""

from __future__ import annotations

import math

import pytest

from ._scenes import FX, SceneBuilder, adjacent_boxes, edge_box, features_of, flat_box


def test_flat_box_all_cups_on_target_and_planar() -> None:
    v = features_of(flat_box()).values
    assert v["active_cups"] == 4
    assert v["cups_on_target"] == 4
    assert v["cups_on_neighbour"] == 0
    assert v["cup_target_share"] == pytest.approx(1.0)
    assert v["cup_background_share"] == pytest.approx(0.0)
    assert v["cup_ring_valid_share"] == pytest.approx(1.0)
    assert v["cup_planarity_max_mm"] < 0.05
    assert v["cup_tilt_max_deg"] < 0.1


def test_cups_split_between_adjacent_boxes() -> None:
    # The pick is 4 px left of the shared edge; the right cups (13.3 px away, 5.3 px wide) lie on box 2.
    v = features_of(adjacent_boxes()).values
    assert v["cups_on_target"] == 2
    assert v["cups_on_neighbour"] == 2
    assert v["cup_target_share"] == pytest.approx(0.5, abs=0.01)
    assert v["cup_neighbour_share"] == pytest.approx(0.5, abs=0.01)
    # Each cup sits wholly on one flat box: every ring is planar though the boxes differ in height.
    assert v["cup_planarity_max_mm"] < 0.05


def test_cup_over_an_edge_is_off_target_and_not_planar() -> None:
    v = features_of(edge_box()).values
    assert v["cups_on_target"] == 2  # the left cups
    assert v["cups_on_neighbour"] == 0
    assert 0.3 < v["cup_background_share"] < 0.5  # the right footprints hang mostly over the floor
    assert v["cup_planarity_max_mm"] > 10.0  # a ring across a 100 mm step
    assert v["cup_planarity_mean_mm"] < v["cup_planarity_max_mm"]  # the left rings are flat


def test_only_active_cups_count() -> None:
    spec = edge_box()
    spec.picks[0].cup_mask = 0b1100  # cups 2 and 3: the two at x = -2 cm, on the box
    v = features_of(spec).values
    assert v["active_cups"] == 2
    assert v["cups_on_target"] == 2
    assert v["cup_target_share"] == pytest.approx(1.0)
    assert v["cup_planarity_max_mm"] < 0.05


def test_wrist_rotation_turns_the_cups() -> None:
    spec = adjacent_boxes()
    spec.picks[0].cup_mask = 0b0011  # cups at x = +2 cm: across the edge, on box 2, at rotation 0
    assert features_of(spec).values["cups_on_neighbour"] == 2
    spec.picks[0].wrist_rotation = math.pi  # now they point left, onto the target
    v = features_of(spec).values
    assert v["cups_on_target"] == 2
    assert v["cups_on_neighbour"] == 0


def test_tilted_box_is_planar_with_the_expected_tilt() -> None:
    slope = 0.5  # mm of depth per pixel; one pixel spans 0.9 m / fx = 1.5 mm at this depth
    spec = (
        SceneBuilder("ramp", 9)
        .box(1, 226, 196, 386, 316, height_mm=100, slope_mm_per_px=slope)
        .pick(1, 305.5, 255.5)
        .build()
    )
    expected = math.degrees(math.atan(slope / (900.0 / FX)))
    v = features_of(spec).values
    assert v["cups_on_target"] == 4
    assert v["cup_planarity_max_mm"] < 0.5  # only the 1 mm quantisation of depth remains
    assert v["cup_tilt_mean_deg"] == pytest.approx(expected, abs=1.5)
    assert v["surface_normal_angle_deg"] == pytest.approx(expected, abs=1.5)
    assert v["approach_normal_angle_deg"] == pytest.approx(expected, abs=1.5)
