"""The lake's one transaction API: one Delta commit per table, then the manifest's; snapshots read
exactly what the manifest recorded; a commit cut short is rolled back by the next transaction; a
retried commit is made once."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import polars as pl
import pyarrow as pa
import pytest
from deltalake import DeltaTable

from pickeval.errors import LakeError
from pickeval.lake import Lake, delta
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.snapshot import MANIFEST_TABLE, NoSuchSnapshotError
from pickeval.lake.transaction import PENDING_FILE, Transaction
from pickeval.schemas.lake import with_format_version

if TYPE_CHECKING:
    from pathlib import Path

SCHEMA = with_format_version(pa.schema([pa.field("pick_id", pa.string()), pa.field("score", pa.float64())]))


def _file(lake: Lake, table: str, name: str, ids: list[str], *, cell: str = "c1") -> Path:
    path = lake.path / table / f"cell_id={cell}" / "date=2026-03-02" / f"{name}.parquet"
    rows = pa.table({"pick_id": ids, "score": [0.5] * len(ids)}, schema=SCHEMA)
    write_atomic(rows, path, WriteLayout())
    return path


def _ids(lake: Lake, table: str) -> list[str]:
    rows = lake.table(table, schema=SCHEMA.append(pa.field("cell_id", pa.string())))
    return sorted(rows["pick_id"].to_pylist())


@pytest.fixture
def lake(tmp_path: Path) -> Lake:
    return Lake(tmp_path / "lake", create=True)


def test_each_table_gets_one_commit_and_the_manifest_records_its_version(lake: Lake) -> None:
    with lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "a", ["p1", "p2"])])
        tx.add(
            "candidates",
            [_file(lake, "candidates", "s", ["p1"]), _file(lake, "candidates", "t", ["p2"], cell="c2")],
        )
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    assert tx.snapshot is not None and tx.snapshot.version == 0
    assert lake.version == 0 and lake.snapshot().table_versions == {"picks": 0, "candidates": 0}
    assert _ids(lake, "candidates") == ["p1", "p2"] and lake.committed_sources() == {"s1"}
    with lake.transaction(app_id="test") as tx:
        tx.remove("picks", lake.files("picks"))
        tx.add("picks", [_file(lake, "picks", "b", ["p3"])])
    assert lake.version == 1 and lake.snapshot().table_versions == {"picks": 1, "candidates": 0}
    assert _ids(lake, "picks") == ["p3"]
    assert _ids(Lake(lake.path, as_of=0), "picks") == ["p1", "p2"]  # time travel
    assert DeltaTable(str(lake.path / "picks")).version() == 1  # one Delta commit each time
    assert DeltaTable(str(lake.path / MANIFEST_TABLE)).version() == 1
    assert not (lake.path / PENDING_FILE).exists()


def test_a_transaction_that_changes_nothing_commits_nothing(lake: Lake) -> None:
    with lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "a", ["p1"])])
    with lake.transaction(app_id="test"):
        pass
    assert lake.version == 0


def test_a_block_that_raises_commits_nothing(lake: Lake) -> None:
    with pytest.raises(RuntimeError), lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "a", ["p1"])])
        raise RuntimeError
    assert lake.version is None and lake.files("picks") == []


def test_outside_files_and_uncommitted_removals_are_refused(lake: Lake, tmp_path: Path) -> None:
    stray = tmp_path / "elsewhere.parquet"
    stray.write_bytes(b"x")
    refusal = r"elsewhere\.parquet: not a file of table 'candidates'"
    with pytest.raises(LakeError, match=refusal), lake.transaction(app_id="test") as tx:
        tx.add("candidates", [stray])
    loose = _file(lake, "candidates", "loose", ["p1"])
    refusal = r"loose\.parquet: not a committed file of table 'candidates'"
    with pytest.raises(LakeError, match=refusal), lake.transaction(app_id="test") as tx:
        tx.remove("candidates", [loose])
    with pytest.raises(NoSuchSnapshotError, match="no commit yet"):
        Lake(lake.path, as_of=0)


def test_tables_committed_before_a_cut_are_rolled_back_by_the_next_transaction(
    lake: Lake, monkeypatch: pytest.MonkeyPatch
) -> None:
    with lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "a", ["p1"])])

    def cut(*_: Any) -> None:
        raise OSError("power cut")

    monkeypatch.setattr(Transaction, "_commit_manifest", cut)
    with pytest.raises(OSError, match="power cut"), lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "b", ["p2"])])
        tx.add("candidates", [_file(lake, "candidates", "s", ["p2"])])
    monkeypatch.undo()
    # each table alone shows its own latest commit; pickeval's snapshot shows none of the cut one
    assert pl.scan_delta(str(lake.path / "picks")).select(pl.len()).collect().item() == 2
    assert _ids(Lake(lake.path), "picks") == ["p1"] and Lake(lake.path).files("candidates") == []
    assert (lake.path / PENDING_FILE).exists()
    with lake.transaction(app_id="test") as tx:  # the next commit first rolls the cut one back
        tx.add("candidates", [_file(lake, "candidates", "t", ["p3"])])
    assert pl.scan_delta(str(lake.path / "picks")).select(pl.len()).collect().item() == 1
    assert _ids(Lake(lake.path), "picks") == ["p1"] and _ids(Lake(lake.path), "candidates") == ["p3"]
    assert not (lake.path / PENDING_FILE).exists()


def test_a_commit_that_reached_the_log_but_raised_is_not_made_twice(
    lake: Lake, monkeypatch: pytest.MonkeyPatch
) -> None:
    with lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "a", ["p1"])])
    write = DeltaTable.create_write_transaction
    calls = []

    def lost_reply(self: DeltaTable, *args: Any, **kwargs: Any) -> None:
        calls.append(args)
        write(self, *args, **kwargs)
        if len(calls) == 1:
            raise OSError("connection reset")  # the commit is in the log, the reply was lost

    monkeypatch.setattr(DeltaTable, "create_write_transaction", lost_reply)
    with lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "b", ["p2"])])
    table = DeltaTable(str(lake.path / "picks"))
    assert table.version() == 1 and table.transaction_version("test") == 1
    assert _ids(Lake(lake.path), "picks") == ["p1", "p2"]


def test_a_damaged_log_entry_is_named_in_one_line(lake: Lake) -> None:
    with lake.transaction(app_id="test") as tx:
        tx.add("picks", [_file(lake, "picks", "a", ["p1"])])
    delta.log_entry(lake.path / "picks", 0).write_text("{not json")
    with pytest.raises(delta.DamagedLogError) as err:
        Lake(lake.path).files("picks")
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"{lake.path / 'picks' / '_delta_log'}: the Delta log cannot")
    assert text.endswith("; run `pickeval lake check --lake LAKE` to see what is damaged")
