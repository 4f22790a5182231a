"""The commit code where mutation testing (``make mutation``, target ``commit``) found its tests
silent: when an S3 lake's pending note is a killed writer's, what a pending note says, the
temporaries a killed writer left, a new file's name."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from deltalake import DeltaTable

from pickeval._version import __version__
from pickeval.errors import LakeError
from pickeval.lake import Lake, delta
from pickeval.lake.layout import PART_PATTERN, Partition
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.snapshot import MANIFEST_TABLE, manifest_file, read_snapshot
from pickeval.lake.transaction import (
    LEASE_S,
    PENDING_FILE,
    Transaction,
    _abandoned,
    _note_body,
    new_file,
    recover,
    remove_temporaries,
    transaction,
    write_new_file,
)
from pickeval.schemas.lake import MANIFEST, with_format_version
from tests.lake._commit_events import record_commit_events

SCHEMA = with_format_version(pa.schema([pa.field("pick_id", pa.string())]))


def _gone_pid() -> int:
    """The id of a process of this machine that has exited (and been reaped)."""
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_note_is_abandoned_when_its_lease_ran_out_or_its_local_writer_is_gone() -> None:
    here = socket.gethostname()
    alive = {"expires": time.time() + 60, "host": here, "pid": os.getpid()}
    assert not _abandoned(alive)
    assert _abandoned({**alive, "expires": time.time() - 1})  # the lease ran out
    assert _abandoned({**alive, "expires": "soon"})  # no lease: nothing says it is alive
    assert _abandoned({"host": here, "pid": os.getpid()})
    assert _abandoned({**alive, "pid": _gone_pid()})  # a process of this machine that is gone
    # another machine's writer, or one without a pid, is alive until its lease runs out
    assert not _abandoned({**alive, "host": f"not-{here}", "pid": _gone_pid()})
    assert not _abandoned({**alive, "pid": str(_gone_pid())})
    assert not _abandoned({**alive, "pid": 1})  # init always runs


def test_a_local_writer_of_another_user_is_alive(monkeypatch: pytest.MonkeyPatch) -> None:
    def not_yours(pid: int, signal: int) -> None:
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "kill", not_yours)  # as a run of another user would answer
    note = {"expires": time.time() + 60, "host": socket.gethostname(), "pid": 12345}
    assert not _abandoned(note)


def test_a_note_names_its_writer_and_holds_the_lake_for_the_lease() -> None:
    before = time.time()
    note = _note_body("pickeval ingest")
    after = time.time()
    assert note["app_id"] == "pickeval ingest"
    assert note["host"] == socket.gethostname() and note["pid"] == os.getpid()
    assert isinstance(note["expires"], float) and before + LEASE_S <= note["expires"] <= after + LEASE_S
    assert isinstance(note["token"], str) and len(note["token"]) == 32
    assert _note_body("x")["token"] != note["token"]


def test_a_local_transaction_s_pending_note_names_its_writer_base_and_tables(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    seen: list[dict[str, object]] = []
    commit_manifest = Transaction._commit_manifest

    def manifest_commit_seeing_the_note(tx: Transaction, *args: object, **kwargs: object) -> None:
        seen.append(json.loads((lake.path / PENDING_FILE).read_text()))
        commit_manifest(tx, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Transaction, "_commit_manifest", manifest_commit_seeing_the_note)
    for base, name in ((None, "a"), (0, "b")):
        with lake.transaction(app_id="tests note") as tx:
            tx.add("picks", [_file(lake, name)])
        assert seen[-1]["base"] == base and seen[-1]["tables"] == ["picks"]
        assert seen[-1]["app_id"] == "tests note" and seen[-1]["pid"] == os.getpid()
    assert not (lake.path / PENDING_FILE).exists()
    assert not list(lake.path.glob(".*.tmp"))  # the note was written beside it, then renamed


def test_temporaries_a_killed_writer_left_go_and_so_do_empty_partition_folders(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    kept = _part(lake, "picks", "c1", "part-aa.parquet")
    left = _part(lake, "picks", "c1", ".part-bb.parquet.0123456789ab.tmp")
    alone = _part(lake, "picks", "c2", ".part-cc.parquet.0123456789ab.tmp")
    other = _part(lake, "scenes", "c1", ".part-dd.parquet.0123456789ab.tmp")
    remove_temporaries(lake, ["picks"])
    assert kept.is_file() and not left.exists()
    assert not alone.exists() and not alone.parent.exists() and alone.parent.parent.is_dir()
    assert other.is_file()  # a table not asked for is left as it is


def test_a_new_file_s_name_is_its_stem_and_a_token_of_twelve_hex_digits(tmp_path: Path) -> None:
    partition = Partition("c1", "2026-03-02")
    first = new_file(tmp_path, "picks", partition, "part-ab12")
    assert first.parent == partition.path(tmp_path, "picks")
    found = PART_PATTERN.match(first.name)  # what the lake's check reads back
    assert found is not None and found["source_id"] == "ab12"
    assert new_file(tmp_path, "picks", partition, "part-ab12") != first


def _part(lake: Path, table: str, cell: str, name: str) -> Path:
    path = Partition(cell, "2026-03-02").path(lake, table) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(b"x")
    return path


def _file_path(lake: Lake, name: str, *, table: str = "picks") -> Path:
    return lake.path / table / "cell_id=c1" / "date=2026-03-02" / f"{name}.parquet"


def _file(
    lake: Lake, name: str, *, table: str = "picks", ids: list[str] | None = None, schema: pa.Schema = SCHEMA
) -> Path:
    path = _file_path(lake, name, table=table)
    ids = ids or [name]
    columns = {f.name: [1] * len(ids) for f in schema if f.name != "pick_id"}
    write_atomic(pa.table({"pick_id": ids, **columns}, schema=schema), path, WriteLayout())
    return path


def _log_actions(root: Path, version: int, kind: str) -> list[dict[str, object]]:
    lines = delta.log_entry(root, version).read_text().splitlines()
    return [json.loads(line)[kind] for line in lines if kind in json.loads(line)]


def test_the_log_records_each_file_s_rows_and_partition_for_outside_engines(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    first = _file(lake, "a", ids=["p1", "p2", "p3"])
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [first])
    (added,) = _log_actions(lake.path / "picks", 0, "add")
    assert json.loads(str(added["stats"])) == {"numRecords": 3}
    assert added["partitionValues"] == {"cell_id": "c1", "date": "2026-03-02"}
    with lake.transaction(app_id="tests") as tx:
        tx.remove("picks", [first])
        tx.add("picks", [_file(lake, "b")])
    (removed,) = _log_actions(lake.path / "picks", 1, "remove")
    assert removed["path"] == "cell_id=c1/date=2026-03-02/a.parquet"
    assert removed["partitionValues"] == {"cell_id": "c1", "date": "2026-03-02"}


def test_files_of_other_columns_in_one_transaction_give_the_table_all_of_them(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    narrow = pa.schema([pa.field("pick_id", pa.string()), pa.field("x", pa.int32())])
    wide = pa.schema(
        [pa.field("pick_id", pa.string()), pa.field("x", pa.int64()), pa.field("y", pa.float64())]
    )
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [_file(lake, "a", schema=with_format_version(narrow))])
        tx.add("picks", [_file(lake, "b", schema=with_format_version(wide))])
    table = delta.open_table(lake.path / "picks")
    fields = {f.name: f.type for f in pa.schema(table.schema().to_arrow())}
    # the permissive union: both files' columns, x widened to int64
    assert fields == {
        "pick_id": pa.string(),
        "x": pa.int64(),
        "y": pa.float64(),
        "cell_id": pa.string(),
        "date": pa.string(),
    }


def test_a_schema_given_with_the_files_gives_the_table_its_columns(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    given = SCHEMA.append(pa.field("score", pa.float64()))  # a column the file lacks: read as null
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [_file(lake, "a")], schema=given)
    names = pa.schema(delta.open_table(lake.path / "picks").schema().to_arrow()).names
    assert names == ["pick_id", "score", "cell_id", "date"]


def test_each_table_s_log_entry_is_made_durable_once_in_one_batch_after_every_table_s_commit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    with lake.transaction(app_id="tests") as tx:  # the tables' first commits create them
        tx.add("picks", [_file(lake, "a")])
        tx.add("scenes", [_file(lake, "a", table="scenes")])
    events = record_commit_events(monkeypatch)
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [_file(lake, "b")])
        tx.add("scenes", [_file(lake, "b", table="scenes")])
    entries = [os.path.realpath(delta.log_entry(lake.path / t, 1)) for t in ("picks", "scenes")]
    last_table_commit = max(k for k, e in enumerate(events) if e.startswith("commit") and "manifest" not in e)
    for entry in entries:
        synced = [k for k, e in enumerate(events) if e == f"fsync {entry}"]
        assert len(synced) == 1 and synced[0] > last_table_commit, events


def test_a_transaction_of_removes_only_reads_no_table_log_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    for name in ("a", "b"):  # the second commit leaves the tables' logs cached, as a long run has them
        with lake.transaction(app_id="tests") as tx:
            tx.add("picks", [_file(lake, name)])
    updates: list[str] = []
    update, init = DeltaTable.update_incremental, DeltaTable.__init__

    def spy(self: DeltaTable) -> None:
        updates.append(self.table_uri)
        update(self)

    def spy_init(self: DeltaTable, *args: object, **kwargs: object) -> None:
        updates.append(f"opened {args[0]}")
        init(self, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(DeltaTable, "update_incremental", spy)
    monkeypatch.setattr(DeltaTable, "__init__", spy_init)
    with lake.transaction(app_id="tests") as tx:
        tx.remove("picks", [p for p in tx.base.files("picks") if p.name == "a.parquet"])
    # the manifest's log once (the base snapshot) and the table's once (its files, for the remove);
    # its schema and its commit take the table as the base read it
    assert sorted(Path(u).name for u in updates) == ["manifest", "picks"], updates
    assert [p.name for p in Lake(lake.path).files("picks")] == ["b.parquet"]


def test_the_snapshot_a_transaction_returns_is_the_one_a_reader_then_reads(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    with lake.transaction(app_id="tests") as tx:
        assert tx.snapshot is None  # until it commits
        tx.add("picks", [_file(lake, "a")])
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    assert tx.snapshot is not None
    read = read_snapshot(lake.path)
    assert (tx.snapshot.lake, tx.snapshot.version) == (read.lake, read.version) == (lake.path, 0)
    assert tx.snapshot.table_versions == read.table_versions == {"picks": 0}
    assert tx.snapshot.manifest.entries == read.manifest.entries
    assert tx.snapshot.manifest_path == read.manifest_path == manifest_file(lake.path)
    assert tx.snapshot.files("picks") == [_file_path(lake, "a")]


def test_the_manifest_table_is_unpartitioned_and_its_file_names_the_pickeval_that_wrote_it(
    tmp_path: Path,
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    for source in ("s1", "s2"):
        with lake.transaction(app_id="tests") as tx:
            tx.manifest.record(ManifestEntry(source, f"/logs/{source}", 1, "mcap", "ok"))
    table = delta.open_table(lake.path / MANIFEST_TABLE)
    assert table.metadata().partition_columns == []
    assert pa.schema(table.schema().to_arrow()).names == MANIFEST.names
    metadata = pq.read_schema(manifest_file(lake.path)).metadata
    assert metadata[b"pickeval.version"] == __version__.encode()


def test_each_table_commit_says_which_operation_and_lake_version_made_it(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    for name in ("a", "b"):
        with lake.transaction(app_id=f"tests {name}") as tx:
            tx.add("picks", [_file(lake, name)])
    history = sorted(DeltaTable(str(lake.path / "picks")).history(), key=lambda c: int(c["version"]))
    assert [(c["pickeval.operation"], c["pickeval.lake_version"]) for c in history] == [
        ("tests a", 0),
        ("tests b", 1),
    ]


def test_a_manifest_commit_racing_another_writer_is_refused_naming_the_lock(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    with lake.transaction(app_id="tests") as tx:
        tx.manifest.record(ManifestEntry("s0", "/logs/s0", 1, "mcap", "ok"))
    with pytest.raises(LakeError) as err, lake.transaction(app_id="tests late") as tx:
        tx.manifest.record(ManifestEntry("s1", "/logs/s1", 1, "mcap", "ok"))
        with transaction(lake.path, app_id="tests other") as other:  # a writer without the lock
            other.manifest.record(ManifestEntry("s2", "/logs/s2", 1, "mcap", "ok"))
    assert str(err.value) == (
        f"{lake.path / MANIFEST_TABLE}: the manifest reached version 2, 1 expected: another writer "
        "committed at the same time; hold the lake's lock (`Lake.lock`) while committing"
    )


def _cut_commit(
    lake: Lake, monkeypatch: pytest.MonkeyPatch, name: str, *, table: str = "picks", replace: bool = False
) -> None:
    """A transaction that commits ``table`` (replacing its files when ``replace``) and is cut before
    its manifest's commit."""

    def cut(*_: object, **__: object) -> None:
        raise OSError("power cut")

    with monkeypatch.context() as patch:
        patch.setattr(Transaction, "_commit_manifest", cut)
        with pytest.raises(OSError, match="power cut"), lake.transaction(app_id="tests cut") as tx:
            if replace:
                tx.remove(table, tx.base.files(table))
            tx.add(table, [_file(lake, name, table=table)])


def _two_tables(lake: Lake) -> None:
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [_file(lake, "a")])
        tx.add("scenes", [_file(lake, "a", table="scenes")])


def test_the_rollback_reads_only_the_tables_the_pending_note_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _two_tables(lake)
    _cut_commit(lake, monkeypatch, "b")
    opened: list[str] = []
    open_table = delta.open_table

    def spy(root: Path, version: int | None = None) -> DeltaTable:
        opened.append(root.name)
        return open_table(root, version)

    monkeypatch.setattr(delta, "open_table", spy)
    recover(lake.path, read_snapshot(lake.path))
    assert set(opened) == {"picks"}  # not scenes: the note says what the cut one committed
    assert [p.name for p in Lake(lake.path).files("picks")] == ["a.parquet"]


@pytest.mark.parametrize("damaged", ["{not json", "[1, 2]", '{"tables": "picks"}'])
def test_a_damaged_pending_note_still_rolls_back_every_table_ahead_of_the_manifest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, damaged: str
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _two_tables(lake)
    _cut_commit(lake, monkeypatch, "b", table="scenes")  # picks, listed first, is up to date
    (lake.path / PENDING_FILE).write_text(damaged)  # no JSON, no object, no list of tables
    with lake.transaction(app_id="tests next") as tx:
        tx.manifest.record(ManifestEntry("s1", "/logs/s1", 1, "mcap", "ok"))
    after = Lake(lake.path)
    assert [p.name for p in after.files("scenes")] == ["a.parquet"]
    assert delta.relative_files(delta.open_table(lake.path / "scenes")) == [
        "cell_id=c1/date=2026-03-02/a.parquet"
    ]
    assert after.committed_sources() == {"s1"} and after.version == 1  # the manifest was not rolled back
    assert not (lake.path / PENDING_FILE).exists()


def test_a_note_naming_a_table_without_a_log_rolls_back_the_others(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A table the cut transaction named whose folder went since (removed by hand) is skipped."""
    lake = Lake(tmp_path / "lake", create=True)
    _two_tables(lake)
    _cut_commit(lake, monkeypatch, "b")
    note = json.loads((lake.path / PENDING_FILE).read_text())
    (lake.path / PENDING_FILE).write_text(json.dumps({**note, "tables": ["candidates", *note["tables"]]}))
    recover(lake.path, read_snapshot(lake.path))
    assert delta.relative_files(delta.open_table(lake.path / "picks")) == [
        "cell_id=c1/date=2026-03-02/a.parquet"
    ]


def test_a_new_data_file_is_written_under_its_stem_and_read_back_whole(tmp_path: Path) -> None:
    rows = pa.table({"pick_id": ["p1", "p2"]}, schema=SCHEMA)
    path = write_new_file(
        tmp_path, "predictions", Partition("c1", "2026-03-02"), "pred-m1-ab", rows, WriteLayout()
    )
    assert path.parent == Partition("c1", "2026-03-02").path(tmp_path, "predictions")
    assert path.name.startswith("pred-m1-ab-") and len(path.name) == len("pred-m1-ab-") + 12 + len(".parquet")
    assert pq.read_table(path).equals(rows)


def test_a_rollback_restores_the_files_the_cut_one_removed_and_says_so_in_the_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _two_tables(lake)
    _cut_commit(lake, monkeypatch, "b", replace=True)  # a.parquet removed, b.parquet added: version 1
    recover(lake.path, read_snapshot(lake.path))
    root = lake.path / "picks"
    table = delta.open_table(root)
    assert table.version() == 2 and delta.relative_files(table) == ["cell_id=c1/date=2026-03-02/a.parquet"]
    assert table.metadata().partition_columns == ["cell_id", "date"]
    partition = {"cell_id": "c1", "date": "2026-03-02"}
    (added,) = _log_actions(root, 2, "add")
    (removed,) = _log_actions(root, 2, "remove")
    assert (added["path"], added["partitionValues"]) == ("cell_id=c1/date=2026-03-02/a.parquet", partition)
    assert (removed["path"], removed["partitionValues"]) == (
        "cell_id=c1/date=2026-03-02/b.parquet",
        partition,
    )
    (info,) = [c for c in DeltaTable(str(root)).history() if int(c["version"]) == 2]
    assert (info["pickeval.operation"], info["pickeval.rolled_back_to"]) == ("rollback", 0)
    assert DeltaTable(str(root)).transaction_version("pickeval rollback") == 2  # made once, if retried


def test_a_note_without_tables_rolls_back_nothing_and_reads_no_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _two_tables(lake)
    (lake.path / PENDING_FILE).write_text(json.dumps({"app_id": "a claim", "token": "t"}))
    opened: list[str] = []
    open_table = delta.open_table

    def spy(root: Path, version: int | None = None) -> DeltaTable:
        opened.append(root.name)
        return open_table(root, version)

    snapshot = read_snapshot(lake.path)
    monkeypatch.setattr(delta, "open_table", spy)
    recover(lake.path, snapshot)
    assert opened == [] and not (lake.path / PENDING_FILE).exists()
