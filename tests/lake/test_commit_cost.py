"""The cost of a commit (issue 21): a transaction reads each table's log once, fsyncs the tables'
new log entries in one batch that ends before the manifest's commit starts, and a table taken as
current without listing its log again is checked to be so."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import pyarrow as pa
from deltalake import DeltaTable

from pickeval.lake import Lake, delta
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.schemas.lake import with_format_version
from tests.lake._commit_events import record_commit_events

if TYPE_CHECKING:
    from pathlib import Path

    import pytest

SCHEMA = with_format_version(pa.schema([pa.field("pick_id", pa.string())]))
TABLES = ("picks", "scenes", "candidates")


def _file(lake: Lake, table: str, name: str) -> Path:
    path = lake.path / table / "cell_id=c1" / "date=2026-03-02" / f"{name}.parquet"
    write_atomic(pa.table({"pick_id": [name]}, schema=SCHEMA), path, WriteLayout())
    return path


def _commit_source(lake: Lake, name: str, *, replace: bool = False) -> None:
    files = {t: _file(lake, t, name) for t in TABLES}
    with lake.lock("test"), lake.transaction(app_id=f"test {name}") as tx:
        for table, path in files.items():
            if replace:
                tx.remove(table, tx.base.files(table))
            tx.add(table, [path])
        tx.manifest.record(ManifestEntry(name, f"/logs/{name}", 1, "mcap", "ok"))


def _calls(monkeypatch: pytest.MonkeyPatch, owner: Any, name: str, seen: list[tuple[str, Any]]) -> None:
    original = getattr(owner, name)

    def spy(*args: Any, **kwargs: Any) -> Any:
        seen.append((name, args))
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, spy)


def test_a_transaction_reads_each_tables_log_once_and_opens_none_afresh(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "a")
    _commit_source(lake, "b")
    seen: list[tuple[str, Any]] = []
    _calls(monkeypatch, DeltaTable, "update_incremental", seen)
    _calls(monkeypatch, DeltaTable, "__init__", seen)
    _commit_source(lake, "c", replace=True)  # lists every table's files for its removes
    names = [n for n, _ in seen]
    # The manifest's log read once (the snapshot the transaction starts from), each table's once.
    assert names.count("update_incremental") == len(TABLES) + 1, names
    assert "__init__" not in names  # no table opened again at the version the cache is at
    assert lake.table("picks", columns=["pick_id"], schema=SCHEMA)["pick_id"].to_pylist() == ["c"]


def test_the_tables_log_entries_are_on_disk_before_the_manifests_commit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "a")
    events = record_commit_events(monkeypatch)
    _commit_source(lake, "b")
    manifest = next(k for k, e in enumerate(events) if e.startswith("commit") and "manifest" in e)
    for table in TABLES:
        entry = os.path.realpath(delta.log_entry(lake.path / table, 1))
        assert f"fsync {entry}" in events[:manifest], (table, events)
        assert f"fsync {os.path.realpath(lake.path / table / delta.LOG_FOLDER)}" in events[:manifest]
        committed = events.index(next(e for e in events if e.startswith("commit") and f"/{table}" in e))
        assert committed < events.index(f"fsync {entry}")  # after the table's commit, in the batch
    manifest_entry = os.path.realpath(delta.log_entry(lake.path / "manifest", 1))
    assert f"fsync {manifest_entry}" in events[manifest:]


def test_a_table_taken_as_current_that_another_writer_moved_on_gets_the_version_made(
    tmp_path: Path,
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "a")
    root = lake.path / "picks"
    cached = delta.latest_table(root)
    assert cached.version() == 0
    # Another writer (holding no lock) commits to the table behind this process's cache.
    other = _file(lake, "picks", "other")
    DeltaTable(str(root)).create_write_transaction(
        [delta.add_action(root, other, partitioned=True)],
        mode="append",
        schema=pa.schema(cached.schema().to_arrow()),
        partition_by=["cell_id", "date"],
    )
    mine = _file(lake, "picks", "mine")
    made = delta.commit(
        root,
        [delta.add_action(root, mine, partitioned=True)],
        schema=SCHEMA,
        partitioned=True,
        app_id="test mine",
        app_version=1,
        metadata={},
        known_version=0,
    )
    assert made == 2  # not the version the stale cache suggested
    listed = {p.rsplit("/", 1)[-1] for p in delta.relative_files(delta.open_table(root, made))}
    assert listed == {"a.parquet", "other.parquet", "mine.parquet"}
