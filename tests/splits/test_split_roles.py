"""Split roles checked pick by pick on hand-built lakes: several picks a scene, known times and cells.

Every pick's role is derived here from its own scene, time or cell and compared with what
`make_split` (and `pickeval split`) stored, so a pick that lands in the wrong role fails the test,
however few such picks there are.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import TYPE_CHECKING

import numpy as np
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_OK
from pickeval.splits import SplitRule, make_split, read_split
from tests.support.pick_lake import DAY_NS, START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
_MINUTE_NS = 60 * 1_000_000_000
TEST_FROM = "2026-03-04"  # two days after START_NS
TEST_FROM_NS = START_NS + 2 * DAY_NS
VALIDATION_FROM = "2026-03-03T18:00"
VALIDATION_FROM_NS = START_NS + DAY_NS + 18 * 60 * _MINUTE_NS


def _three_days(cell: str = "cell-a") -> list[LoggedScene]:
    """A scene every 2 minutes for three days, one to four picks each, and scenes exactly at the cuts."""
    stamps = [START_NS + k * 2 * _MINUTE_NS for k in range(3 * 720)]
    stamps += [TEST_FROM_NS - 1, VALIDATION_FROM_NS - 1]
    stamps = sorted(set(stamps) | {TEST_FROM_NS, VALIDATION_FROM_NS})
    return [LoggedScene(cell, stamp, picks=1 + k % 4) for k, stamp in enumerate(stamps)]


def _stored(lake: Path, name: str) -> dict[str, tuple[str, str]]:
    """pick id -> (role, group key) as stored."""
    rows = read_split(lake, name)
    columns = (rows[c].to_pylist() for c in ("pick_id", "role", "group_key"))
    return {pick: (role, key) for pick, role, key in zip(*columns, strict=True)}


def _stamps(scenes: list[LoggedScene], scene_of: dict[str, str]) -> dict[str, int]:
    stamp_of_scene = {s.scene_id: s.stamp_ns for s in scenes}
    return {pick: stamp_of_scene[scene] for pick, scene in scene_of.items()}


def _assert_groups_hold_one_role(stored: dict[str, tuple[str, str]]) -> Counter[str]:
    """Every group key holds picks of one role; returns the groups per role."""
    roles_of: dict[str, set[str]] = defaultdict(set)
    for role, key in stored.values():
        roles_of[key].add(role)
    assert all(len(r) == 1 for r in roles_of.values())
    return Counter(next(iter(r)) for r in roles_of.values())


def test_a_scene_split_never_straddles_scenes_of_several_picks(tmp_path: Path) -> None:
    scenes = [LoggedScene("cell-a", START_NS + k * _MINUTE_NS, picks=2 + k % 3) for k in range(600)]
    scene_of = write_pick_lake(tmp_path / "lake", scenes)
    make_split(tmp_path / "lake", name="scenes")
    stored = _stored(tmp_path / "lake", "scenes")
    assert stored.keys() == scene_of.keys()
    roles_of_scene: dict[str, set[str]] = defaultdict(set)
    for pick, (role, key) in stored.items():
        assert key == scene_of[pick]
        roles_of_scene[scene_of[pick]].add(role)
    assert len(roles_of_scene) == 600 and all(len(r) == 1 for r in roles_of_scene.values())
    shares = Counter(next(iter(r)) for r in roles_of_scene.values())
    assert min(shares.values()) > 50  # every role has scenes: the test is not passed by one role


def test_a_time_split_with_a_validation_period_is_exact_at_both_cuts(tmp_path: Path) -> None:
    scenes = _three_days()
    lake = tmp_path / "lake"
    scene_of = write_pick_lake(lake, scenes)
    result = runner.invoke(
        app,
        [
            "split",
            "--lake",
            str(lake),
            "--name",
            "time",
            "--strategy",
            "time",
            "--test-from",
            TEST_FROM,
            "--validation-from",
            VALIDATION_FROM,
        ],
    )
    assert result.exit_code == EXIT_OK, result.output
    stored = _stored(lake, "time")
    stamps = _stamps(scenes, scene_of)
    for pick, (role, _) in stored.items():
        stamp = stamps[pick]
        earlier = "validation" if stamp >= VALIDATION_FROM_NS else "train"
        expected = "test" if stamp >= TEST_FROM_NS else earlier
        assert role == expected, (pick, stamp - TEST_FROM_NS, role)
    at_cut = [p for p, s in stamps.items() if s in (TEST_FROM_NS, VALIDATION_FROM_NS)]
    assert {stored[p][0] for p in at_cut} == {"test", "validation"}


def test_a_time_split_without_a_validation_period_draws_validation_from_the_earlier_blocks(
    tmp_path: Path,
) -> None:
    scenes = _three_days()
    lake = tmp_path / "lake"
    scene_of = write_pick_lake(lake, scenes)
    rule = SplitRule(strategy="time", test_from=TEST_FROM)
    report = make_split(lake, name="time", rule=rule)
    stored = _stored(lake, "time")
    stamps = _stamps(scenes, scene_of)
    test = {p for p, (role, _) in stored.items() if role == "test"}
    assert test == {p for p, s in stamps.items() if s >= TEST_FROM_NS}  # the pick at test_from too
    blocks = _assert_groups_hold_one_role({p: v for p, v in stored.items() if p not in test})
    # 288 ten-minute blocks before test_from, validation drawn with 0.15 / (0.70 + 0.15) of them.
    held = blocks["train"] + blocks["validation"]
    share = blocks["validation"] / held
    sd = np.sqrt(0.15 / 0.85 * (0.70 / 0.85) / held)
    assert held == 288 and abs(share - 0.15 / 0.85) < 4 * sd, (blocks, share)
    assert report.roles["train"] > 3 * report.roles["validation"]
    # Picks arriving later (the next day) are test; no stored pick moves.
    later = [LoggedScene("cell-a", TEST_FROM_NS + DAY_NS + k * _MINUTE_NS, picks=2) for k in range(30)]
    added = write_pick_lake(lake, later, tag="b")
    grown = make_split(lake, name="time", rule=rule)
    assert (grown.added, grown.existing) == (60, len(stored))
    after = _stored(lake, "time")
    assert {p: after[p] for p in stored} == stored
    assert {after[p][0] for p in added} == {"test"}


def test_a_cell_split_holds_out_every_pick_of_its_cells_and_no_other(tmp_path: Path) -> None:
    scenes = [s for cell in ("cell-a", "cell-b", "cell-c") for s in _three_days(cell)]
    lake = tmp_path / "lake"
    scene_of = write_pick_lake(lake, scenes)
    cell_of = {s.scene_id: s.cell_id for s in scenes}
    make_split(lake, name="held", rule=SplitRule(strategy="cell", test_cells=("cell-c",)))
    stored = _stored(lake, "held")
    test = {p for p, (role, _) in stored.items() if role == "test"}
    assert test == {p for p, scene in scene_of.items() if cell_of[scene] == "cell-c"}
    blocks = _assert_groups_hold_one_role({p: v for p, v in stored.items() if p not in test})
    share = blocks["validation"] / (blocks["train"] + blocks["validation"])
    assert abs(share - 0.15 / 0.85) < 0.05, blocks
    result = runner.invoke(
        app,
        [
            *("split", "--lake", str(lake), "--name", "cells", "--strategy", "cell"),
            *("--test-cells", "cell-c", "--validation-cells", "cell-b"),
        ],
    )
    assert result.exit_code == EXIT_OK, result.output
    expected = {"cell-a": "train", "cell-b": "validation", "cell-c": "test"}
    stored = _stored(lake, "cells")
    assert {p: role for p, (role, _) in stored.items()} == {
        p: expected[cell_of[scene]] for p, scene in scene_of.items()
    }
