"""``pickeval lake check`` reads what the snapshot lists: a data file its Delta log lists but the disk
lacks is named, and ``repair`` takes it and its source's other files out of the lake in one commit."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pickeval.lake import Lake
from pickeval.lake.check import check_lake, repair_lake
from pickeval.lake.manifest import DAMAGED
from tests.support.pick_lake import START_NS, LoggedScene, write_pick_lake

if TYPE_CHECKING:
    from pathlib import Path


def test_a_missing_data_file_is_named_and_its_source_taken_out(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    write_pick_lake(lake, [LoggedScene("c1", START_NS), LoggedScene("c2", START_NS)])
    (gone,) = [p for p in Lake(lake).files("picks") if "c1" in str(p)]
    gone.unlink()
    report = check_lake(lake)
    (item,) = report.damaged
    assert item.path == gone.relative_to(lake)
    assert item.reason == f"{gone}: missing, though the table's Delta log lists it"
    assert item.source_id is not None
    before = Lake(lake).version
    repaired = repair_lake(lake)
    assert repaired.sources_missing == {item.source_id: f"{item.source_id}.mcap"}
    store = Lake(lake)
    assert store.version == (before or 0) + 1
    assert {p.parent.parent.name for p in store.files("picks")} == {"cell_id=c2"}
    assert {p.parent.parent.name for p in store.files("scenes")} == {"cell_id=c2"}  # the source's other files
    assert {e.source_id: e.status for e in store.manifest.entries}[item.source_id] == DAMAGED
    assert check_lake(lake).ok
