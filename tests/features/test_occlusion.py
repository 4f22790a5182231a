"""``occlusion_share`` on scenes segmented as the bundled cells segment them: eroded borders, so touching
items are 5 px apart in the instance image, with known answers.

Geometry of the answers: the target's visible part is a rectangle of ``56 x 96`` px after erosion (2 px
off every side), whose 4-connected border has ``2 * (56 + 96) - 4 = 300`` pixels. The item on it starts
5 px to the right of the target's last column. With the default reach of 8 px a border pixel is covered
when the item is at most 8 px away: the whole right column (96 px) and, in the top and bottom rows, the
3 further pixels within 8 px of the item's first column: 102 of 300.
"""

from __future__ import annotations

import numpy as np
import pytest

from pickeval.features.config import FeatureConfig

from ._scenes import SceneBuilder, SceneSpec, erode_segments, features_of

COVERED_SIDE = (96 + 2 * 3) / 300  # see the module docstring


def _item_on_target(index: int = 20) -> SceneSpec:
    """Box 1 (60 mm high, 100 x 100 px) with box 2 (40 mm thick) lying on its right 40 columns and
    reaching 40 px beyond it; one pick on each."""
    spec = (
        SceneBuilder("item_on_target", index)
        .box(1, 200, 200, 300, 300, height_mm=60)
        .box(2, 260, 200, 340, 300, height_mm=100, cls=2)
        .pick(1, 230.0, 250.0)
        .pick(2, 300.0, 250.0)
        .build()
    )
    return erode_segments(spec)


def _occlusion(spec: SceneSpec, k: int = 0, config: FeatureConfig | None = None) -> float:
    return features_of(spec, k, config).values["occlusion_share"]


def test_the_segmentation_gap_is_five_pixels() -> None:
    instances = _item_on_target().instances
    row = instances[250]
    assert np.flatnonzero(row == 1).max() == 257 and np.flatnonzero(row == 2).min() == 262


def test_an_item_resting_on_the_target_covers_its_side() -> None:
    spec = _item_on_target()
    assert _occlusion(spec, 0) == pytest.approx(COVERED_SIDE)
    assert _occlusion(spec, 1) == 0.0  # the item on top: nothing higher next to it


def test_a_ring_narrower_than_the_gap_never_sees_the_item() -> None:
    # Feature set v1 looked 3 px outside the target: across the 5-px gap it found nothing.
    spec = _item_on_target()
    assert _occlusion(spec, 0, FeatureConfig(occlusion_ring_px=3)) == 0.0
    assert _occlusion(spec, 0, FeatureConfig(occlusion_ring_px=5)) == pytest.approx(96 / 300)


def test_neighbours_at_the_same_height_or_lower_do_not_cover() -> None:
    level = (
        SceneBuilder("level_neighbours", 21)
        .box(1, 200, 200, 300, 300, height_mm=60)
        .box(2, 300, 200, 380, 300, height_mm=62, cls=2)  # within the 5 mm margin
        .pick(1, 230.0, 250.0)
        .build()
    )
    assert _occlusion(erode_segments(level)) == 0.0
    alone = SceneBuilder("alone", 22).box(1, 200, 200, 300, 300, height_mm=60).pick(1, 250.0, 250.0).build()
    assert _occlusion(erode_segments(alone)) == 0.0
    # The item lying on the target is higher than it: the target's border beside it is not covered.
    assert _occlusion(_item_on_target(), 1) == 0.0


def test_a_taller_item_against_the_edge_reads_like_one_on_top() -> None:
    # A 100 mm box standing on the floor against the target's right edge gives the same depth and
    # segments as a 40 mm item lying on it: from above the two cannot be told apart.
    beside = (
        SceneBuilder("taller_beside", 23)
        .box(1, 200, 200, 260, 300, height_mm=60)
        .box(2, 260, 200, 340, 300, height_mm=100, cls=2)
        .pick(1, 230.0, 250.0)
        .build()
    )
    beside = erode_segments(beside)
    on_top = _item_on_target()
    assert np.array_equal(beside.instances, on_top.instances) and np.array_equal(beside.depth, on_top.depth)
    assert _occlusion(beside) == pytest.approx(COVERED_SIDE)


def test_an_item_lying_across_the_target_covers_both_parts() -> None:
    # A bar 40 px wide across the middle of a 160 x 100 px target splits it into two 56 x 96 parts.
    spec = (
        SceneBuilder("item_across", 24)
        .box(1, 200, 200, 360, 300, height_mm=60)
        .box(2, 260, 190, 300, 310, height_mm=100, cls=2)
        .pick(1, 230.0, 250.0)
        .build()
    )
    v = features_of(erode_segments(spec)).values
    assert v["segment_components"] == 2
    assert v["occlusion_share"] == pytest.approx(2 * (96 + 2 * 3) / 600)


def test_a_diagonal_edge_is_within_reach() -> None:
    # Across a 45-degree edge the eroded gap is widest (about 6.4 px): the default reach still spans it.
    spec = SceneBuilder("diagonal", 25).box(1, 200, 200, 300, 300, height_mm=60).pick(1, 220.0, 220.0).build()
    rows, cols = np.mgrid[0 : spec.depth.shape[0], 0 : spec.depth.shape[1]]
    diamond = (np.abs(cols - 300) + np.abs(rows - 300) <= 50) & (cols < 340) & (rows < 340)
    spec.depth[diamond] = 1000 - 100
    spec.instances[diamond] = 2
    spec.segments.append((2, 2, 0.9))
    spec = erode_segments(spec)
    assert 0.0 < _occlusion(spec) < 0.5
    assert _occlusion(spec, config=FeatureConfig(occlusion_ring_px=5)) < _occlusion(spec)


def test_no_depth_on_the_target_leaves_it_unknown() -> None:
    spec = _item_on_target()
    spec.depth[200:300, 200:260] = 0
    row = features_of(spec)
    assert np.isnan(row.values["occlusion_share"])
    assert "no_depth_on_segment" in (row.nan_reason or "")
