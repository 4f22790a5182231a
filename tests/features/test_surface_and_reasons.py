"""Surface features, and NaN with a recorded reason where inputs are bad or missing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pickeval.features.config import FeatureConfig
from pickeval.features.expert import pick_features
from pickeval.features.scene import SceneContext, SceneObservation

from ._scenes import adjacent_boxes, empty_segment, features_of, flat_box, no_depth, observation, pick


def test_flat_surface() -> None:
    v = features_of(flat_box()).values
    assert v["surface_normal_angle_deg"] < 0.1
    assert v["surface_roughness_mm"] < 0.05
    assert v["surface_curvature_per_m"] < 0.1
    assert v["depth_gradient_mm_per_px"] == 0.0


def test_depth_gradient_sees_a_nearby_step() -> None:
    # 4 px from a 20 mm step: the patch (7 px half side) reaches over it.
    assert features_of(adjacent_boxes()).values["depth_gradient_mm_per_px"] > 0.5


def test_curved_surface_has_curvature() -> None:
    spec = flat_box()
    cols = np.mgrid[216:296, 246:366][1]
    # A cylinder of radius 0.1 m along v: depth rises by x^2 / (2 r) away from the axis at u = 305.5.
    x_m = (cols - 305.5) * 0.9 / 600.0
    spec.depth[216:296, 246:366] = np.rint(900 + 1000 * x_m**2 / 0.2).astype(np.uint16)
    v = features_of(spec).values
    # Mean curvature of a cylinder is 1 / (2 r) = 5 / m; the quadric fit sees it to within depth steps.
    assert 2.0 < v["surface_curvature_per_m"] < 8.0


def test_missing_depth_gives_nan_depth_features_and_a_reason() -> None:
    row = features_of(no_depth())
    assert row.nan_reason == "missing_depth"
    for name in ("cup_planarity_mean_mm", "surface_normal_angle_deg", "pick_height_m", "occlusion_share"):
        assert math.isnan(row.values[name]), name
    # What does not need depth is still there.
    assert row.values["cups_on_target"] == 4
    assert row.values["segment_area_px"] == 9600


def test_empty_segment_gives_nan_item_features_and_a_reason() -> None:
    row = features_of(empty_segment())
    assert row.nan_reason is not None
    assert "empty_segment" in row.nan_reason.split(";")
    assert "unknown_segment" in row.nan_reason.split(";")
    assert math.isnan(row.values["segment_area_px"])
    assert math.isnan(row.values["semantic_class"])
    assert row.values["cups_on_target"] == 0


def test_missing_scene() -> None:
    spec = flat_box()
    row = pick_features(pick(spec), None, None, FeatureConfig())
    assert row.nan_reason == "missing_scene"
    assert row.values["picker_score"] == pytest.approx(0.5)
    assert math.isnan(row.values["cups_on_target"])


def test_undecodable_image_is_recorded() -> None:
    spec = flat_box()
    obs = SceneObservation.from_blobs(
        spec.scene_id,
        {"rgb": None, "depth": b"garbage", "instances": None},
        observation(spec).intrinsics,
        ({1: 0}, {1: 0.9}),
    )
    assert obs.depth_mm is None
    config = FeatureConfig()
    row = pick_features(pick(spec), obs, SceneContext.from_observation(obs, config), config)
    assert row.nan_reason is not None
    assert {"bad_image:depth", "missing_depth", "missing_instances"} <= set(row.nan_reason.split(";"))


def test_no_active_cups() -> None:
    spec = flat_box()
    spec.picks[0].cup_mask = 0
    row = features_of(spec)
    assert row.nan_reason == "no_active_cups"
    assert row.values["active_cups"] == 0
    assert math.isnan(row.values["cup_target_share"])


def test_pick_outside_image() -> None:
    spec = flat_box()
    spec.picks[0].u = -5.0
    row = features_of(spec)
    assert row.nan_reason is not None
    assert "pick_outside_image" in row.nan_reason
    assert math.isnan(row.values["cup_target_share"])
    assert row.values["segment_area_px"] == 9600


def test_pick_depth_falls_back_to_the_depth_image() -> None:
    spec = flat_box()
    spec.picks[0].z_m = float("nan")
    v = features_of(spec).values
    assert v["cups_on_target"] == 4  # cups projected at the 0.9 m read from the depth image
    assert v["segment_area_cm2"] == pytest.approx(216.0, rel=1e-3)


def test_no_depth_around_the_pick_is_recorded() -> None:
    spec = flat_box()
    spec.depth[216:296, 246:366] = 0  # a transparent box: segmented, but no depth on it
    row = features_of(spec)
    assert row.nan_reason is not None
    reasons = set(row.nan_reason.split(";"))
    assert {"no_depth_on_segment", "no_surface_at_pick", "no_ring_depth"} <= reasons
    assert row.values["segment_valid_depth_share"] == 0.0
    assert row.values["cup_ring_valid_share"] == 0.0
    assert row.values["cups_on_target"] == 4
