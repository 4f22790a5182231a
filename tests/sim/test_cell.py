"""The cell as a sequence of scenes: time, tote changes, determinism."""

from __future__ import annotations

import itertools
from dataclasses import replace
from datetime import UTC, datetime

import numpy as np
import pytest

from pickeval.schemas.outcomes import Outcome
from pickeval.sim.cell import DAY_NS, NS, PickCell
from pickeval.sim.config import CellConfig, ScheduleConfig


def test_stamps_advance_within_shifts_and_span_days() -> None:
    schedule = ScheduleConfig(
        cycle_time_s=600.0, cycle_jitter_s=0.0, shift_start_hour=6.0, shift_end_hour=10.0
    )
    cell = PickCell(replace(CellConfig(), schedule=schedule), render_colour=False)
    stamps = [s.stamp_ns for s in cell.run(60)]
    assert all(b > a for a, b in itertools.pairwise(stamps))
    hours = {datetime.fromtimestamp(t / NS, tz=UTC).hour for t in stamps}
    assert hours <= {6, 7, 8, 9}
    assert (stamps[-1] - stamps[0]) > 2 * DAY_NS  # 4 h shifts of 10-minute cycles: 24 scenes a day


def test_successful_pick_removes_the_target_and_the_tote_is_refilled() -> None:
    cell = PickCell(CellConfig(), render_colour=False)
    refills = 0
    for scene in cell.run(80):
        refills += scene.refilled
        if scene.outcome is Outcome.SUCCESS:
            assert scene.target_uid not in {it.uid for it in cell.tote.items}
        assert len(cell.tote.items) >= 1
    assert refills >= 1


def test_attempts_link_to_scenes_and_candidates() -> None:
    cell = PickCell(CellConfig(), render_colour=False)
    ids = []
    for scene in cell.run(10):
        assert scene.executed is not None and scene.executed in scene.candidates
        assert scene.executed.target_instance_id in set(scene.segmentation.segment_ids.tolist())
        assert scene.stamp_ns < scene.attempt_ns < scene.outcome_ns
        ids.append(scene.attempt_id)
    assert ids == sorted(set(ids))


def test_same_seed_same_scenes_other_seed_other_scenes() -> None:
    a = [s for s in PickCell(CellConfig(seed=3)).run(3)]
    b = [s for s in PickCell(CellConfig(seed=3)).run(3)]
    c = [s for s in PickCell(CellConfig(seed=4)).run(3)]
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.rgb, y.rgb) and np.array_equal(x.depth_mm, y.depth_mm)
        assert x.outcome == y.outcome and x.executed == y.executed
    assert not np.array_equal(a[0].depth_mm, c[0].depth_mm)


def test_observation_shapes_and_encodings() -> None:
    scene = next(iter(PickCell(CellConfig()).run(1)))
    assert scene.rgb.shape == (512, 612, 3) and scene.rgb.dtype == np.uint8
    assert scene.depth_mm.shape == (512, 612) and scene.depth_mm.dtype == np.uint16
    assert scene.segmentation.instances.dtype == np.uint16
    valid = scene.depth_mm[scene.depth_mm > 0]
    assert 900 < np.median(valid) < 1250  # the tote floor is 1.2 m from the camera
    assert 0.001 < (scene.depth_mm == 0).mean() < 0.2  # holes at edges and on transparent items


def test_cell_ids_sharing_a_prefix_draw_different_scenes() -> None:
    # The whole id seeds the stream: a fleet copy (suffix -1) of a cell is not the cell itself.
    first = next(iter(PickCell(CellConfig(cell_id="item-cell", seed=7), render_colour=False).run(1)))
    copy = next(iter(PickCell(CellConfig(cell_id="item-cell-1", seed=7), render_colour=False).run(1)))
    again = next(iter(PickCell(CellConfig(cell_id="item-cell", seed=7), render_colour=False).run(1)))
    assert not np.array_equal(first.depth_mm, copy.depth_mm)
    assert np.array_equal(first.depth_mm, again.depth_mm)


def test_each_tote_gets_the_next_id_when_it_is_exchanged() -> None:
    cfg = CellConfig(cell_id="cell-q")
    assert cfg.tote.scenes_per_tote == 45
    scenes = list(PickCell(cfg, render_colour=False).run(100))
    ids = [s.tote_id for s in scenes]
    assert ids[:45] == ["cell-q-T00001"] * 45
    assert ids[45:90] == ["cell-q-T00002"] * 45 and ids[90:] == ["cell-q-T00003"] * 10
    # A new id exactly where the cell exchanged its tote (a refill of the same tote keeps it).
    for before, after in itertools.pairwise(scenes):
        exchanged = after.index % cfg.tote.scenes_per_tote == 0
        assert (after.tote_id != before.tote_id) == exchanged
        assert not exchanged or after.refilled
    other = next(iter(PickCell(CellConfig(cell_id="cell-r"), render_colour=False).run(1)))
    assert other.tote_id == "cell-r-T00001"  # ids are unique across cells


def test_tote_ids_change_no_scene_around_an_exchange() -> None:
    # Scenes 8 and 9 (an exchange between them) as the cell drew them before totes had ids: the ids
    # come from a counter, never from a random stream, so every stamp, target and outcome stays.
    cfg = replace(CellConfig(), tote=replace(CellConfig().tote, scenes_per_tote=8))
    scenes = list(PickCell(cfg).run(9))
    pinned = [
        (1772431287298045643, 8, Outcome.SUCCESS, 12, 0.9952102940329783),
        (1772431386630342683, 9, Outcome.SUCCESS, 39, 0.9996610862290853),
    ]
    for scene, (stamp, attempt, outcome, target, p_success) in zip(scenes[7:], pinned, strict=True):
        assert (scene.stamp_ns, scene.attempt_id, scene.outcome, scene.target_uid) == (
            stamp,
            attempt,
            outcome,
            target,
        )
        assert scene.physics is not None and scene.physics.p_success == pytest.approx(p_success, abs=1e-9)
    assert [s.tote_id for s in scenes[7:]] == ["cell-a-T00001", "cell-a-T00002"]


def test_a_cell_without_colour_draws_the_same_scenes() -> None:
    # Skipping the colour image must not shift the sensor stream: depth, segmentation, candidates and
    # outcomes are those of the cell that renders it (analyses replay cells without colour).
    cfg = replace(CellConfig(), seed=11)
    with_colour = list(PickCell(cfg).run(12))
    without = list(PickCell(cfg, render_colour=False).run(12))
    assert not any(s.rgb.any() for s in without) and all(s.rgb.any() for s in with_colour)
    for a, b in zip(with_colour, without, strict=True):
        np.testing.assert_array_equal(a.depth_mm, b.depth_mm)
        np.testing.assert_array_equal(a.segmentation.instances, b.segmentation.instances)
        assert (a.stamp_ns, a.outcome, a.target_uid, a.tote_id) == (
            b.stamp_ns,
            b.outcome,
            b.target_uid,
            b.tote_id,
        )
        assert len(a.candidates) == len(b.candidates)
        if a.physics is not None:
            assert b.physics is not None and a.physics.probabilities == b.physics.probabilities
