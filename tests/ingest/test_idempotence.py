from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

from pickeval.ingest.pipeline import IngestOptions, IngestReport, ingest
from pickeval.lake import Lake
from pickeval.lake.manifest import Manifest
from pickeval.schemas.lake import TABLES, scene_key
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

OPTIONS = IngestOptions(topic_map=any_size_map())


def _ingest(logs: Path, lake: Path, **changes: object) -> IngestReport:
    options = IngestOptions(topic_map=any_size_map(), **changes)  # type: ignore[arg-type]
    return ingest([logs], lake, options=options)


def _files(lake: Path) -> dict[str, int]:
    """Every data file of the lake's snapshot with its modification time."""
    store = Lake(lake)
    return {str(p.relative_to(lake)): p.stat().st_mtime_ns for t in TABLES for p in store.files(t)}


def _count(lake: Path, table: str) -> int:
    rows: int = Lake(lake).table(table).num_rows
    return rows


def test_the_same_sources_twice_add_nothing(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    write_cell_log(logs / "cell-a" / "one", scenes=3)
    write_cell_log(logs / "cell-a" / "two.bag", fmt="ros1", scenes=3, start_ns=START_NS + 10**12)
    first = _ingest(logs, lake)
    assert [r.status for r in first.results] == ["ok", "ok"]
    files = _files(lake)
    scenes, picks = _count(lake, "scenes"), _count(lake, "picks")
    assert (scenes, picks) == (6, 6)

    again = _ingest(logs, lake, workers=2)
    assert [r.status for r in again.results] == ["skipped", "skipped"]
    assert _files(lake) == files  # not one file rewritten
    assert (_count(lake, "scenes"), _count(lake, "picks")) == (scenes, picks)
    assert len(Manifest.load(lake).entries) == 2


def test_a_new_source_adds_only_its_rows(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    write_cell_log(logs / "cell-a" / "one", scenes=3)
    _ingest(logs, lake)
    before = _files(lake)
    write_cell_log(logs / "cell-a" / "two", scenes=2, start_ns=START_NS + 10**12)
    report = _ingest(logs, lake)
    assert sorted(r.status for r in report.results) == ["ok", "skipped"]
    after = _files(lake)
    assert all(after[name] == mtime for name, mtime in before.items() if name != "manifest.parquet")
    assert _count(lake, "scenes") == 5
    assert _count(lake, "candidates") == 5 * 3


def test_a_changed_source_replaces_its_own_rows(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    bag = logs / "cell-a" / "one"
    write_cell_log(logs / "cell-a" / "other", scenes=2, start_ns=START_NS + 10**12)
    old = write_cell_log(bag, scenes=4)
    _ingest(logs, lake)
    old_sid = Manifest.load(lake).committed_at(str(bag))[0].source_id
    before = Lake(lake).version
    shutil.rmtree(bag)
    new = write_cell_log(bag, scenes=3, start_ns=START_NS + 5 * 10**9)  # same path, other bytes
    report = _ingest(logs, lake)
    assert sorted(r.status for r in report.results) == ["ok", "skipped"]
    other_sid = Manifest.load(lake).committed_at(str(logs / "cell-a" / "other"))[0].source_id
    scenes = Lake(lake).table("scenes").to_pylist()
    from_bag = {s["scene_id"] for s in scenes if s["source_id"] != other_sid}
    assert from_bag == {scene_key("cell-t", s) for s in new.scene_stamps}
    assert not from_bag & {scene_key("cell-t", s) for s in old.scene_stamps}
    assert _count(lake, "scenes") == 3 + 2
    assert _count(lake, "picks") == 3 + 2
    # the old version's files are out of the lake's snapshot, and still read by the snapshot before
    assert not [p for t in TABLES for p in Lake(lake).files(t) if p.name == f"part-{old_sid}.parquet"]
    earlier = Lake(lake, as_of=before).table("scenes")
    assert set(earlier["scene_id"].to_pylist()) >= {scene_key("cell-t", s) for s in old.scene_stamps}
    statuses = {e.source_id: e.status for e in Manifest.load(lake).entries}
    assert statuses[old_sid] == "superseded"


def test_force_reingests_in_place(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    write_cell_log(logs / "cell-a" / "one", scenes=3)
    _ingest(logs, lake)
    before = _files(lake)
    report = _ingest(logs, lake, force=True)
    assert [r.status for r in report.results] == ["ok"]
    after = _files(lake)
    assert set(after) == set(before)
    assert all(after[name] != before[name] for name in before)  # every file written anew
    assert (_count(lake, "scenes"), _count(lake, "picks")) == (3, 3)
    assert [e.status for e in Manifest.load(lake).entries] == ["ok"]


def test_the_same_scenes_in_two_sources_are_held_once(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    write_cell_log(logs / "cell-a" / "a-copy", scenes=4)  # same cell and stamps, other bytes (format)
    write_cell_log(logs / "cell-a" / "b-copy.bag", fmt="ros1", scenes=4)
    report = _ingest(logs, lake, workers=2)
    assert [r.name.rsplit("/", 1)[-1] for r in report.results] == ["a-copy", "b-copy.bag"]
    assert _count(lake, "scenes") == 4
    assert _count(lake, "picks") == 4
    assert _count(lake, "scene_images") == 4
    assert _count(lake, "candidates") == 4 * 3
    quarantine = Lake(lake).table("quarantine").to_pylist()
    kinds = sorted(r["kind"] for r in quarantine)
    assert kinds == ["duplicate_pick"] * 4 + ["duplicate_scene"] * 4
    assert all(r["source_path"].endswith("b-copy.bag") and "a-copy" in r["reason"] for r in quarantine)
    second = report.results[1]
    assert second.counts["rows"]["scenes"] == 0 and second.counts["quarantine"]["duplicate_scene"] == 4
    # the first source stays the owner on a rerun
    assert [r.status for r in _ingest(logs, lake).results] == ["skipped", "skipped"]
    assert _count(lake, "scenes") == 4
