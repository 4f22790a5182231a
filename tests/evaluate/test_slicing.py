"""Slice labels land on their own picks, in the caller's order, on a lake of several cells and days."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import TYPE_CHECKING

import numpy as np

from pickeval.evaluate.slicing import slice_labels
from pickeval.lake import Lake
from tests.support.pick_lake import DAY_NS, START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from pathlib import Path


def test_each_pick_gets_the_labels_of_its_own_cell_and_day(tmp_path: Path) -> None:
    scenes = [
        LoggedScene(cell, START_NS + k * DAY_NS // 3, picks=1 + k % 3)
        for cell in ("cell-a", "cell-b", "cell-c")
        for k in range(9)
    ]
    scene_of = write_pick_lake(tmp_path / "lake", scenes)
    by_scene = {s.scene_id: s for s in scenes}
    picks = sorted(scene_of)
    # An order unrelated to the lake's (nor sorted, nor reversed): labels must follow it.
    order = [picks[k] for k in np.random.default_rng(4).permutation(len(picks))]
    labels = slice_labels(Lake(tmp_path / "lake"), order, ["cell_id", "date"])
    expected_cells = [by_scene[scene_of[p]].cell_id for p in order]
    expected_days = [
        datetime.fromtimestamp(by_scene[scene_of[p]].stamp_ns / 1e9, tz=UTC).date().isoformat() for p in order
    ]
    assert labels["cell_id"].tolist() == expected_cells
    assert labels["date"].tolist() == expected_days
    assert len(set(expected_days)) == 3 and len(set(expected_cells)) == 3
    # A subset in yet another order: the labels of exactly those picks.
    subset = order[::-5]
    again = slice_labels(Lake(tmp_path / "lake"), subset, ["cell_id"])
    assert again["cell_id"].tolist() == [by_scene[scene_of[p]].cell_id for p in subset]
