"""The tote floor and rectangle: enclosed by the walls, beside farther ground, under clutter."""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.features.tote import estimate_floor

from ._scenes import FLOOR_MM, HEIGHT, RIM_PX, WIDTH, PickSpec, SceneBuilder, features_of, flat_box

SETTINGS = {"percentile": 98.0, "band_mm": 100.0, "tolerance_mm": 15.0}


def _small_tote() -> tuple[np.ndarray, np.ndarray]:
    """A tote of 400 x 350 px standing on ground 30 mm below its floor, walls 9 px thick."""
    depth = np.full((HEIGHT, WIDTH), FLOOR_MM + 30, np.uint16)
    depth[80:430, 100:500] = FLOOR_MM - 250  # walls (rim) ...
    depth[89:421, 109:491] = FLOOR_MM  # ... around the floor
    instances = np.zeros_like(depth)
    depth[200:260, 200:300], instances[200:260, 200:300] = FLOOR_MM - 80, 1
    return depth, instances


def test_floor_enclosed_by_the_rim() -> None:
    spec = flat_box()
    floor = estimate_floor(spec.depth, spec.instances, **SETTINGS)
    assert floor.depth_mm == FLOOR_MM
    assert floor.enclosed
    rect = floor.tote
    assert (rect.u0, rect.v0) == pytest.approx((RIM_PX, RIM_PX), abs=3)
    assert (rect.u1, rect.v1) == pytest.approx((WIDTH - RIM_PX - 1, HEIGHT - RIM_PX - 1), abs=3)


def test_floor_of_a_tote_on_farther_ground() -> None:
    depth, instances = _small_tote()
    floor = estimate_floor(depth, instances, **SETTINGS)
    assert floor.depth_mm == FLOOR_MM  # not the ground outside, 30 mm farther
    assert floor.enclosed
    rect = floor.tote
    assert (rect.u0, rect.v0, rect.u1, rect.v1) == pytest.approx((109, 89, 490, 420), abs=3)


def test_floor_under_clutter_and_holes() -> None:
    depth, instances = _small_tote()
    depth[100:400, 120:480], instances[100:400, 120:480] = FLOOR_MM - 60, 2  # items hide most floor
    depth[::7, ::5] = 0  # holes
    floor = estimate_floor(depth, instances, **SETTINGS)
    assert floor.depth_mm == FLOOR_MM


def test_floor_filling_the_view_and_no_depth() -> None:
    depth = np.full((HEIGHT, WIDTH), FLOOR_MM, np.uint16)  # no walls in view: the floor reaches the border
    depth[200:300, 200:300] = FLOOR_MM - 100
    floor = estimate_floor(depth, None, **SETTINGS)
    assert floor.depth_mm == FLOOR_MM
    assert not floor.enclosed
    assert floor.tote.u0 == 0 and floor.tote.v1 == pytest.approx(HEIGHT - 1, abs=3)
    empty = estimate_floor(np.zeros_like(depth), None, **SETTINGS)
    assert np.isnan(empty.depth_mm)
    assert not empty.tote.from_floor


def test_heights_and_wall_distance_use_the_tote_not_the_ground() -> None:
    spec = SceneBuilder("small_tote", 40).build()
    spec.depth[:], spec.instances[:] = _small_tote()
    spec.segments.append((1, 0, 0.9))
    spec.picks.append(PickSpec(target=1, u=250.0, v=230.0, z_m=(FLOOR_MM - 80) / 1000.0))
    v = features_of(spec).values
    assert v["floor_depth_m"] == pytest.approx(FLOOR_MM / 1000.0)
    assert v["pick_height_m"] == pytest.approx(0.08, abs=1e-3)
    assert v["wall_distance_px"] == pytest.approx(250.0 - 109, abs=3)  # the left wall, not the image edge
