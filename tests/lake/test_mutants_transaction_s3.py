"""The S3 lake's commit protocol where mutation testing (``make mutation``, target ``commit``) found
it untested by the lake's own tests: the pending note a transaction creates, holds, deletes or leaves
expired; a live writer's note waited for, then refused in one line; a killed writer's taken over and
its table commits rolled back. Small transactions on moto's S3 server (`tests.support.s3`)."""

from __future__ import annotations

import json
import os
import re
import socket
import subprocess
import sys
import time
from typing import TYPE_CHECKING

import pyarrow as pa
import pytest

from pickeval.errors import LakeError, LakeLockedError
from pickeval.lake import Lake, delta, storage
from pickeval.lake import transaction as transaction_module
from pickeval.lake.layout import PART_PATTERN
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.snapshot import manifest_log_stamp
from pickeval.lake.transaction import (
    LEASE_S,
    PENDING_FILE,
    UNREADABLE_NOTE,
    Transaction,
    transaction,
    upload_new_file,
)
from pickeval.schemas.lake import with_format_version
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available

if TYPE_CHECKING:
    from pathlib import Path

    from deltalake import DeltaTable

    from pickeval.lake.snapshot import Snapshot

pytestmark = pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)

SCHEMA = with_format_version(pa.schema([pa.field("pick_id", pa.string())]))


def _upload(
    lake: Lake, tmp_path: Path, name: str, ids: list[str], *, schema: pa.Schema = SCHEMA, table: str = "picks"
) -> Path:
    local = tmp_path / f"{table}-{name}.parquet"
    columns = {f.name: [1] * len(ids) for f in schema if f.name != "pick_id"}
    write_atomic(pa.table({"pick_id": ids, **columns}, schema=schema), local, WriteLayout())
    return upload_new_file(local, lake.path / table / "cell_id=c1" / "date=2026-03-02" / f"{name}.parquet")


def _note(lake: Lake) -> dict[str, object] | None:
    pending = lake.path / PENDING_FILE
    if not storage.exists(pending):
        return None
    note: dict[str, object] = json.loads(storage.read_bytes(pending))
    return note


def _notes_at_manifest_commits(lake: Lake, monkeypatch: pytest.MonkeyPatch) -> list[dict[str, object] | None]:
    """The pending note as each manifest commit of ``lake`` finds it, from now on."""
    seen: list[dict[str, object] | None] = []
    commit_manifest = Transaction._commit_manifest

    def manifest_commit_seeing_the_note(tx: Transaction, *args: object, **kwargs: object) -> None:
        seen.append(_note(lake))
        commit_manifest(tx, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Transaction, "_commit_manifest", manifest_commit_seeing_the_note)
    return seen


def _gone_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


@pytest.fixture
def lake(s3_env: S3Env) -> Lake:
    return Lake(s3_env.uri("lake"), create=True)


def test_a_transaction_holds_its_note_then_writes_its_tables_in_it_and_deletes_it(
    lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = _notes_at_manifest_commits(lake, monkeypatch)
    before = time.time()
    with lake.transaction(app_id="tests one") as tx:
        held = _note(lake)
        path = _upload(lake, tmp_path, "a", ["p1", "p2"])
        uploaded = path.name
        tx.add("picks", [path])
    assert held is not None and set(held) == {"app_id", "token", "expires", "host", "pid"}
    assert held["app_id"] == "tests one" and held["host"] == socket.gethostname()
    assert held["pid"] == os.getpid()
    assert isinstance(held["expires"], float) and held["expires"] >= before + LEASE_S
    # before the manifest's commit the note names the tables committed, on which base
    assert seen == [{**held, "base": None, "tables": ["picks"]}]
    assert _note(lake) is None
    assert Lake(lake.path).version == 0 and [p.name for p in Lake(lake.path).files("picks")] == [uploaded]
    assert uploaded.startswith("a-") and len(uploaded) == len("a-") + 12 + len(".parquet")


def test_a_transaction_that_raises_before_any_commit_deletes_its_note(lake: Lake) -> None:
    with pytest.raises(RuntimeError, match="cut"), lake.transaction(app_id="tests cut"):
        assert _note(lake) is not None
        raise RuntimeError("cut")
    assert _note(lake) is None
    with lake.transaction(app_id="tests after") as tx:  # at once: nothing holds the lake
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    assert Lake(lake.path).committed_sources() == {"s1"}


def test_a_transaction_cut_after_its_table_commit_leaves_its_note_expired_for_the_next_to_roll_back(
    lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _cut_on_s3(lake, tmp_path, monkeypatch)
    left = _note(lake)
    assert left is not None and left["expires"] == 0 and left["tables"] == ["picks"]
    started = time.monotonic()
    with Lake(lake.path).transaction(app_id="tests next") as tx:
        second = _upload(lake, tmp_path, "c", ["p3"])
        tx.add("picks", [second])
    assert time.monotonic() - started < 10  # no wait for a note that says its writer is done
    after = Lake(lake.path)
    # the cut one's table commit rolled back: only the second file is in the table
    assert after.version == 0 and after.files("picks") == [second]
    assert _note(lake) is None


def test_a_live_writer_s_note_is_waited_for_then_refused_in_one_line(lake: Lake) -> None:
    note = {"app_id": "pickeval ingest", "token": "t", "expires": time.time() + 600}
    note |= {"host": socket.gethostname(), "pid": os.getpid()}
    storage.write_bytes(lake.path / PENDING_FILE, json.dumps(note).encode())
    started = time.monotonic()
    with pytest.raises(LakeLockedError) as err, transaction(lake.path, app_id="tests waiting", wait_s=1.5):
        pass
    assert 1.5 <= time.monotonic() - started < 10
    assert str(err.value) == (
        f"{storage.uri(lake.path)}: another run (pickeval ingest) has been committing to the lake for "
        "over 2 s; run again when it finished"
    )
    assert _note(lake) == note  # the other run's note is left as it is
    nameless = {k: v for k, v in note.items() if k != "app_id"}  # a note of another tool
    storage.write_bytes(lake.path / PENDING_FILE, json.dumps(nameless).encode())
    nameless_refusal = r": another run \(unknown\) has been committing to the lake for over 0 s"
    with (
        pytest.raises(LakeLockedError, match=nameless_refusal),
        transaction(lake.path, app_id="tests waiting", wait_s=0.2),
    ):
        pass


def test_a_killed_local_writer_s_note_is_taken_over_at_once(lake: Lake, tmp_path: Path) -> None:
    note = {"app_id": "pickeval ingest", "token": "t", "expires": time.time() + 600, "tables": []}
    note |= {"host": socket.gethostname(), "pid": _gone_pid()}
    storage.write_bytes(lake.path / PENDING_FILE, json.dumps(note).encode())
    started = time.monotonic()
    with lake.transaction(app_id="tests taking over") as tx:
        held = _note(lake)
        tx.add("picks", [_upload(lake, tmp_path, "a", ["p1"])])
    assert time.monotonic() - started < 10
    assert held is not None and held["app_id"] == "tests taking over" and held["token"] != "t"
    assert tx.took_over == "t" and held["took_over"] == "t"  # the token of the note it took over
    assert "tables" not in held  # its rollback is committed: the note names no tables any more
    assert Lake(lake.path).version == 0 and _note(lake) is None


def test_a_take_over_names_the_tables_it_rolls_back_and_reads_only_those(
    lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [_upload(lake, tmp_path, "a", ["p1"])])
        tx.add("scenes", [_upload(lake, tmp_path, "s", ["p1"], table="scenes")])

    def cut(*_: object, **__: object) -> None:
        raise RuntimeError("cut before the manifest's commit")

    with monkeypatch.context() as patch:
        patch.setattr(Transaction, "_commit_manifest", cut)
        with pytest.raises(RuntimeError, match="cut"), lake.transaction(app_id="tests cut") as tx:
            tx.add("picks", [_upload(lake, tmp_path, "b", ["p2"])])
    seen: list[tuple[object, list[str]]] = []
    roll_back = transaction_module._roll_back
    open_table = delta.open_table

    def rolling_back(root: Path, snapshot: Snapshot, tables: list[str] | None) -> None:
        note = _note(lake)
        seen.append((None if note is None else note.get("tables"), []))
        roll_back(root, snapshot, tables)

    def spy(root: Path, version: int | None = None) -> DeltaTable:
        if seen:
            seen[-1][1].append(root.name)
        return open_table(root, version)

    monkeypatch.setattr(transaction_module, "_roll_back", rolling_back)
    monkeypatch.setattr(delta, "open_table", spy)
    with lake.transaction(app_id="tests next") as tx:
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    # while it rolls back, the taker's note names the tables (a taker killed then leaves them to the next)
    assert len(seen) == 1 and seen[0][0] == ["picks"] and set(seen[0][1]) == {"picks"}
    assert [p.name for p in Lake(lake.path).files("picks")] == [p.name for p in tx.base.files("picks")]
    assert len(Lake(lake.path).files("picks")) == 1


def test_a_run_whose_note_was_taken_over_stops_before_its_first_table_commit_saying_when_its_lease_ran_out(
    lake: Lake, tmp_path: Path
) -> None:
    for lease_s, pause_s, ago in ((600.0, 0.0, "0"), (0.2, 1.8, None)):
        with (
            pytest.raises(LakeLockedError) as err,
            transaction(lake.path, app_id="tests stalled", lease_s=lease_s) as tx,
        ):
            tx.add("picks", [_upload(lake, tmp_path, "a", ["p1"])])
            time.sleep(pause_s)
            other = {"app_id": "other", "token": "theirs", "expires": time.time() + 600}
            storage.write_bytes(lake.path / PENDING_FILE, json.dumps(other).encode())  # taken over
        text = str(err.value)
        found = re.fullmatch(
            rf"{re.escape(storage.uri(lake.path))}: this run's pending note was taken over by another run "
            r"\(its lease ran out (\d+) s ago: a stalled run, or a clock far off\); nothing of this run was "
            r"committed: run again",
            text,
        )
        assert found is not None, text
        assert found[1] == ago if ago is not None else 1 <= int(found[1]) <= 30, text
        assert _note(lake) == other and Lake(lake.path).version is None
        storage.remove(lake.path / PENDING_FILE)


def test_a_failed_transaction_leaves_a_note_that_is_no_longer_its_own_to_its_writer(lake: Lake) -> None:
    other = {"app_id": "other", "token": "not-ours", "expires": time.time() + 600}
    with pytest.raises(RuntimeError, match="cut"), lake.transaction(app_id="tests"):
        storage.write_bytes(lake.path / PENDING_FILE, json.dumps(other).encode())  # taken over meanwhile
        raise RuntimeError("cut")
    assert _note(lake) == other


def test_an_s3_lake_s_commit_stamp_counts_its_manifest_log_s_objects(lake: Lake) -> None:
    assert manifest_log_stamp(lake.path) == -1  # no commit yet
    stamps = []
    for source in ("s1", "s2"):
        with lake.transaction(app_id="tests") as tx:
            tx.manifest.record(ManifestEntry(source, f"/logs/{source}", 1, "mcap", "ok"))
        stamps.append(manifest_log_stamp(lake.path))
    assert stamps == [1, 2]  # one log entry a commit


def test_a_reported_file_is_committed_with_what_its_writer_reported(lake: Lake, tmp_path: Path) -> None:
    narrow = SCHEMA.append(pa.field("x", pa.int32())).append(pa.field("first_only", pa.int64()))
    wide = SCHEMA.append(pa.field("x", pa.int64())).append(pa.field("score", pa.float64()))
    path = _upload(lake, tmp_path, "a", ["p1", "p2"], schema=narrow)
    size, _ = storage.file_stat(path)
    with lake.transaction(app_id="tests reported") as tx:
        tx.add_reported("picks", path, size=size, rows=2, modified_ms=1_700_000_000_123, schema=narrow)
        other = _upload(lake, tmp_path, "b", ["p3"], schema=wide)
        tx.add_reported("picks", other, size=storage.file_stat(other)[0], rows=1, modified_ms=1, schema=wide)
    assert Lake(lake.path).files("picks") == sorted([path, other])
    entry = storage.read_bytes(delta.log_entry(lake.path / "picks", 0)).decode()
    added = {a["path"]: a for a in (json.loads(line).get("add") for line in entry.splitlines()) if a}
    first = added[f"cell_id=c1/date=2026-03-02/{path.name}"]
    assert (first["size"], first["modificationTime"]) == (size, 1_700_000_000_123)
    assert json.loads(first["stats"]) == {"numRecords": 2}
    assert first["partitionValues"] == {"cell_id": "c1", "date": "2026-03-02"}
    fields = {f.name: f.type for f in pa.schema(delta.open_table(lake.path / "picks").schema().to_arrow())}
    # the permissive union of the reported schemas: x widened to int64
    assert fields == {
        "pick_id": pa.string(),
        "x": pa.int64(),
        "first_only": pa.int64(),
        "score": pa.float64(),
        "cell_id": pa.string(),
        "date": pa.string(),
    }


def test_a_reported_file_outside_its_table_is_refused(lake: Lake, tmp_path: Path) -> None:
    path = _upload(lake, tmp_path, "a", ["p1"])
    with pytest.raises(LakeError) as err, lake.transaction(app_id="tests") as tx:
        tx.add_reported("scenes", path, size=1, rows=1, modified_ms=1, schema=SCHEMA)
    assert str(err.value) == (
        f"{path}: not a file of table 'scenes' ({lake.path / 'scenes'}); write it there before adding it"
    )


def test_a_staged_file_moves_to_a_write_once_name_on_s3(lake: Lake, tmp_path: Path) -> None:
    staged = tmp_path / "staged.parquet"
    write_atomic(pa.table({"pick_id": ["p1"]}, schema=SCHEMA), staged, WriteLayout())
    target = lake.path / "picks" / "cell_id=c1" / "date=2026-03-02" / "part-aa.parquet"
    with lake.transaction(app_id="tests") as tx:
        moved = tx.move_in("picks", staged, target)
    assert moved.parent == target.parent and moved != target
    assert moved.name.startswith("part-aa-") and PART_PATTERN.match(moved.name)
    assert Lake(lake.path).files("picks") == [moved] and not storage.exists(target)
    assert storage.read_bytes(moved) == staged.read_bytes()


def test_a_note_gone_between_the_put_and_its_read_is_claimed_again_at_once(
    lake: Lake, monkeypatch: pytest.MonkeyPatch
) -> None:
    put = storage.put_if_absent
    tries: list[str] = []

    def lost_once(path: Path, data: bytes) -> str | None:
        tries.append(path.name)
        return None if len(tries) == 1 else put(path, data)  # another run's note, deleted since

    monkeypatch.setattr(storage, "put_if_absent", lost_once)
    started = time.monotonic()
    with lake.transaction(app_id="tests") as tx:
        held = _note(lake)
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    assert tries == [PENDING_FILE, PENDING_FILE] and time.monotonic() - started < 5
    assert held is not None and held["app_id"] == "tests"
    assert Lake(lake.path).committed_sources() == {"s1"} and _note(lake) is None


def _cut_on_s3(lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A transaction that commits ``picks`` and is cut before its manifest's commit; its token."""

    def cut(*_: object, **__: object) -> None:
        raise RuntimeError("cut before the manifest's commit")

    with monkeypatch.context() as patch:
        patch.setattr(Transaction, "_commit_manifest", cut)
        with pytest.raises(RuntimeError, match="cut"), lake.transaction(app_id="tests cut") as tx:
            tx.add("picks", [_upload(lake, tmp_path, "b", ["p2"])])
    note = _note(lake)
    assert note is not None
    return str(note["token"])


def test_a_take_over_whose_rollback_fails_leaves_its_note_expired_naming_the_tables(
    lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    token = _cut_on_s3(lake, tmp_path, monkeypatch)

    def failing(*_: object) -> None:
        raise RuntimeError("rollback failed")

    monkeypatch.setattr(transaction_module, "_roll_back", failing)
    with pytest.raises(RuntimeError, match="rollback failed"), lake.transaction(app_id="tests taker"):
        pass
    left = _note(lake)
    assert left is not None and left["expires"] == 0 and left["tables"] == ["picks"]
    assert left["app_id"] == "tests taker" and left["took_over"] == token


@pytest.mark.parametrize("then", ["commits", "fails"])
def test_a_take_over_whose_note_is_taken_during_its_rollback_stops_and_leaves_it(
    lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, then: str
) -> None:
    _cut_on_s3(lake, tmp_path, monkeypatch)
    other = {"app_id": "other", "token": "theirs", "expires": time.time() + 600}
    roll_back = transaction_module._roll_back

    def overtaken(root: Path, snapshot: Snapshot, tables: list[str] | None) -> None:
        roll_back(root, snapshot, tables)
        storage.write_bytes(lake.path / PENDING_FILE, json.dumps(other).encode())
        if then == "fails":
            raise RuntimeError("rollback failed")

    monkeypatch.setattr(transaction_module, "_roll_back", overtaken)
    expected = LakeLockedError if then == "commits" else RuntimeError
    with pytest.raises(expected) as err, lake.transaction(app_id="tests taker"):
        pass
    if then == "commits":
        assert str(err.value).startswith(f"{storage.uri(lake.path)}: this run's pending note was taken over")
    assert _note(lake) == other


def test_a_note_that_is_json_but_no_object_is_taken_over_at_once(lake: Lake) -> None:
    storage.write_bytes(lake.path / PENDING_FILE, b"[1, 2]")
    started = time.monotonic()
    with lake.transaction(app_id="tests") as tx:
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    assert time.monotonic() - started < 10 and tx.took_over == UNREADABLE_NOTE
    assert Lake(lake.path).committed_sources() == {"s1"} and _note(lake) is None


@pytest.mark.parametrize(("pause_s", "renewed"), [(1.0, False), (6.8, True)])
def test_a_writer_renews_its_lease_before_a_commit_once_half_of_it_is_gone(
    lake: Lake, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, pause_s: float, renewed: bool
) -> None:
    """A lease of 12 s: a commit 1 s in keeps the note as it is; one 7 s in (over half of it gone,
    not yet two thirds) renews it first."""
    seen = _notes_at_manifest_commits(lake, monkeypatch)
    with transaction(lake.path, app_id="tests lease", lease_s=12.0) as tx:
        held = _note(lake)
        tx.add("picks", [_upload(lake, tmp_path, "a", ["p1"])])
        time.sleep(pause_s)
    assert held is not None and seen and seen[0] is not None
    first, at_commit = float(held["expires"]), float(seen[0]["expires"])  # type: ignore[arg-type]
    assert (at_commit > first) == renewed, (first, at_commit)
    assert Lake(lake.path).version == 0 and _note(lake) is None


def test_a_writer_never_deletes_a_note_made_after_it_deleted_its_own(
    lake: Lake, monkeypatch: pytest.MonkeyPatch
) -> None:
    other = {"app_id": "next", "token": "theirs", "expires": time.time() + 600}
    commit = Transaction.commit

    def commit_then_another_claims(tx: Transaction) -> Snapshot:
        made = commit(tx)  # deletes this writer's note
        assert _note(lake) is None
        storage.put_if_absent(lake.path / PENDING_FILE, json.dumps(other).encode())  # the next writer's
        return made

    monkeypatch.setattr(Transaction, "commit", commit_then_another_claims)
    with lake.transaction(app_id="tests") as tx:
        tx.manifest.record(ManifestEntry("s1", "/logs/a", 1, "mcap", "ok"))
    assert _note(lake) == other
