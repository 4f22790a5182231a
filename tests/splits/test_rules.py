"""Splits: deterministic, grouped, stored, extended without moving a pick; every strategy."""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING

import numpy as np
import pyarrow.compute as pc
import pytest

from pickeval.errors import ConfigError
from pickeval.lake import Lake
from pickeval.splits import SplitRule, make_split, read_split, split_rule
from tests.support.model_lake import copy_lake

if TYPE_CHECKING:
    from pathlib import Path

_NS = 1_000_000_000


def _roles(lake: Path, name: str) -> dict[str, str]:
    rows = read_split(lake, name)
    return dict(zip(rows.column("pick_id").to_pylist(), rows.column("role").to_pylist(), strict=True))


def test_scene_rule_is_deterministic_grouped_and_near_its_shares() -> None:
    rule = SplitRule()
    scenes = [f"scene-{k}" for k in range(20_000)]
    roles, keys = rule.assign(scenes, ["c"] * len(scenes), np.zeros(len(scenes), np.int64))
    again, _ = SplitRule().assign(scenes, ["c"] * len(scenes), np.zeros(len(scenes), np.int64))
    np.testing.assert_array_equal(roles, again)
    assert keys == scenes
    shares = np.bincount(roles, minlength=3) / len(scenes)
    np.testing.assert_allclose(shares, [0.70, 0.15, 0.15], atol=0.01)
    other, _ = SplitRule(salt="another").assign(scenes, ["c"] * len(scenes), np.zeros(len(scenes), np.int64))
    assert (other != roles).mean() > 0.3


def test_block_rule_keeps_consecutive_scenes_together() -> None:
    rule = SplitRule(strategy="block", block_minutes=10)
    stamps = np.arange(600, dtype=np.int64) * 9 * _NS  # a scene every 9 s: 90 minutes
    roles, keys = rule.assign([f"s{k}" for k in range(600)], ["cell"] * 600, stamps)
    by_block: dict[str, set[int]] = {}
    for role, key in zip(roles.tolist(), keys, strict=True):
        by_block.setdefault(key, set()).add(role)
    assert len(by_block) == 9 and all(len(r) == 1 for r in by_block.values())


def test_time_rule_tests_on_the_future() -> None:
    rule = SplitRule(strategy="time", test_from="2026-03-02T12:00", validation_from="2026-03-02T06:00")
    base = 1_772_409_600 * _NS  # 2026-03-02T00:00Z
    stamps = base + np.array([1, 7, 13], dtype=np.int64) * 3600 * _NS
    roles, _ = rule.assign(["a", "b", "c"], ["x"] * 3, stamps)
    assert roles.tolist() == [0, 1, 2]


def test_cell_rule_holds_out_cells() -> None:
    rule = SplitRule(strategy="cell", test_cells=("b",), validation_cells=("c",))
    roles, _ = rule.assign(["1", "2", "3"], ["a", "b", "c"], np.zeros(3, np.int64))
    assert roles.tolist() == [0, 2, 1]


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"train": 0.8}, "must sum to 1"),
        ({"strategy": "time"}, "test_from is required"),
        ({"strategy": "time", "test_from": "yesterday"}, "not an ISO 8601"),
        ({"strategy": "cell"}, "test_cells is required"),
        ({"strategy": "cell", "test_cells": ("a",), "validation_cells": ("a",)}, "both test and validation"),
        ({"strategy": "random"}, "strategy"),
    ],
)
def test_bad_rules_are_refused(fields: dict[str, object], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        SplitRule(**fields)  # type: ignore[arg-type]


def test_a_stored_split_never_straddles_scenes_and_is_stable(lake_copy: Path) -> None:
    report = make_split(lake_copy, name="scenes")
    assert report.added == Lake(lake_copy).table("picks", columns=["pick_id"]).num_rows
    rows = read_split(lake_copy, "scenes")
    pairs = set(zip(rows["scene_id"].to_pylist(), rows["role"].to_pylist(), strict=True))
    per_scene = Counter(scene for scene, _ in pairs)
    assert max(per_scene.values()) == 1
    files = sorted((lake_copy / "splits").rglob("split-scenes-*.parquet"))
    assert len(files) == len(Lake(lake_copy).partitions("picks"))  # one file per partition
    again = make_split(lake_copy, name="scenes")
    assert (again.added, again.existing) == (0, report.added)
    assert sorted((lake_copy / "splits").rglob("split-scenes-*.parquet")) == files
    assert split_rule(lake_copy, "scenes") == SplitRule()


def test_new_picks_get_a_role_by_the_same_rule_and_old_ones_stay(sim_lake: Path, tmp_path: Path) -> None:
    full = copy_lake(sim_lake, tmp_path / "full")
    young = copy_lake(sim_lake, tmp_path / "young")
    # The young lake holds one cell only: the other cell's logs "arrive later" (committed again).
    store = Lake(young)
    later = sorted({p.cell_id for p in store.partitions("picks")})[-1]
    arriving = {t: [p for p in store.files(t) if f"cell_id={later}" in p.parts] for t in ("picks", "scenes")}
    with store.transaction(app_id="tests later logs") as tx:
        for table, files in arriving.items():
            tx.remove(table, files)
    make_split(young, name="grow", rule=SplitRule(strategy="block"))
    before = _roles(young, "grow")
    with store.transaction(app_id="tests later logs") as tx:
        for table, files in arriving.items():
            tx.add(table, files)
    grown = make_split(young, name="grow", rule=SplitRule(strategy="block"))
    assert grown.added > 0 and grown.existing == len(before)
    after = _roles(young, "grow")
    assert {p: after[p] for p in before} == before
    make_split(full, name="grow", rule=SplitRule(strategy="block"))
    assert _roles(full, "grow") == after  # the same as assigning everything at once


def test_another_rule_under_an_existing_name_is_refused(lake_copy: Path) -> None:
    make_split(lake_copy, name="mine")
    with pytest.raises(ConfigError, match="exists with another rule"):
        make_split(lake_copy, name="mine", rule=SplitRule(strategy="block"))


def test_unknown_split_names_the_ones_there_are(lake_copy: Path) -> None:
    with pytest.raises(ConfigError, match=r"no split 'nope' \(splits: default\)"):
        read_split(lake_copy, "nope")
    with pytest.raises(ConfigError, match="split name"):
        make_split(lake_copy, name="../escape")
    rows = read_split(lake_copy, "default", role="test")
    assert set(pc.unique(rows["role"]).to_pylist()) == {"test"}
