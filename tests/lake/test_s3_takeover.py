"""Taking over the pending note of a writer whose lease ran out, on S3 (moto's server on loopback).

A writer stalls (SIGSTOP: alive, so only its lease lets others in, as for a writer on another
machine) holding the lake's note, with a lease of one second (`transaction`'s ``lease_s``). Writers
of their own processes then find its expired note in the same millisecond: exactly one takes it over
(a conditional PUT on the note's ETag) and rolls back the stalled writer's unrecorded table commit;
the others wait for the taker and commit one after another on the newer snapshots. No commit is
lost or made twice, and the latest snapshot is whole. A stalled writer that resumes after the
takeover is fenced out: it renews its lease before each commit, conditionally, so it stops there
(before its first commit, or after one that the taker rolled back).
"""

from __future__ import annotations

import json
import signal
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa
import pytest

from pickeval.errors import ConfigError
from pickeval.lake import Lake, delta, storage
from pickeval.lake.transaction import PENDING_FILE, UNREADABLE_NOTE, transaction
from tests.lake._note_writers import SCHEMA, data_file
from tests.support.processes import start_module
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available

if TYPE_CHECKING:
    import subprocess
    from collections.abc import Callable

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)]

LEASE_S = 1.0
START_S = 120  # a writer process imports pyarrow and delta-rs: seconds on a loaded machine


def _start(*args: str) -> subprocess.Popen[bytes]:
    return start_module("tests.lake._note_writers", *args)


def _until(done: Callable[[], bool], what: str, process: subprocess.Popen[bytes]) -> None:
    deadline = time.monotonic() + START_S
    while not done():
        if process.poll() is not None:
            _, err = process.communicate()
            pytest.fail(f"{what}: the writer exited with {process.returncode}: {err.decode()[-3000:]}")
        assert time.monotonic() < deadline, f"{what}: not after {START_S} s"
        time.sleep(0.02)


def _stopped(process: subprocess.Popen[bytes]) -> bool:
    stat = Path(f"/proc/{process.pid}/stat").read_text()  # the state follows the parenthesised name
    return stat.rpartition(")")[2].split()[0] == "T"


def _stall(lake: Path, step: str) -> tuple[subprocess.Popen[bytes], dict[str, object]]:
    """A writer stopped at ``step`` holding the lake's note (lease `LEASE_S`), and its note."""
    process = _start("stall", storage.uri(lake), step, str(LEASE_S), "k")
    _until(lambda: _stopped(process), f"stall at {step}", process)
    note = json.loads(storage.read_bytes(lake / PENDING_FILE))
    assert isinstance(note, dict)
    return process, note


def _race(lake: Path, tmp_path: Path, count: int, note: dict[str, object]) -> list[dict[str, object]]:
    """``count`` writers, each ready with its file, let go at once after ``note`` expired."""
    go = tmp_path / "go"
    ready = [tmp_path / f"ready-{i}" for i in range(count)]
    writers = [_start("write", storage.uri(lake), str(go), str(r), f"w{i}") for i, r in enumerate(ready)]
    for flag, writer in zip(ready, writers, strict=True):
        _until(flag.exists, "ready", writer)
    expires = note["expires"]
    assert isinstance(expires, float)
    time.sleep(max(0.0, expires - time.time()) + 0.05)
    go.touch()
    results = []
    for writer in writers:
        out, err = writer.communicate(timeout=300)
        assert writer.returncode == 0, err.decode()[-3000:]
        results.append(json.loads(out.decode().strip().splitlines()[-1]))
    starts = [float(r["started"]) for r in results]
    assert max(starts) - min(starts) < 1.0  # they reached the lake together (a loaded machine lags)
    return results


def _ids(lake: Path, table: str) -> list[str]:
    rows = Lake(lake).table(table, schema=SCHEMA.append(pa.field("cell_id", pa.string())))
    return sorted(rows["pick_id"].to_pylist())


def _whole(lake: Path) -> None:
    """Every table's latest commit is the one the latest manifest records: nothing unrecorded."""
    for table, version in Lake(lake).snapshot().table_versions.items():
        assert delta.open_table(lake / table).version() == version, table
    assert not storage.exists(lake / PENDING_FILE)


@pytest.fixture
def lake(s3_env: S3Env) -> Path:
    """A lake on S3 of one commit: a row ``base`` in picks and in scenes."""
    lake = Path(s3_env.uri("lake"))
    with transaction(lake, app_id="base") as tx:
        for table in ("picks", "scenes"):
            tx.add(table, [data_file(lake, table, "base")])
    return lake


def test_writers_finding_one_expired_note_at_once_take_it_over_once_and_all_commit(
    lake: Path, tmp_path: Path
) -> None:
    stalled, note = _stall(lake, "after-first-table")
    try:
        assert note["tables"] == ["picks", "scenes"] and delta.open_table(lake / "picks").version() == 1
        results = _race(lake, tmp_path, 3, note)
    finally:
        stalled.send_signal(signal.SIGCONT)  # it wakes up before its second table's commit ...
        out, err = stalled.communicate(timeout=300)
    assert stalled.returncode == 0, err.decode()[-3000:]
    # ... renews its lease there, finds its note taken over, and commits nothing more
    assert "pending note was taken over" in json.loads(out.decode().strip().splitlines()[-1])["error"]
    assert [r["took_over"] for r in results if r["took_over"] is not None] == [note["token"]]
    assert sorted(int(str(r["version"])) for r in results) == [1, 2, 3]  # one after another
    store = Lake(lake)
    assert store.version == 3 and store.committed_sources() == {"w0", "w1", "w2"}
    assert _ids(lake, "picks") == ["base", "w0", "w1", "w2"]  # the stalled one's row rolled back
    assert _ids(lake, "scenes") == ["base"]
    history = delta.open_table(lake / "picks").history()
    assert sum(h.get("pickeval.operation") == "rollback" for h in history) == 1
    _whole(lake)


def test_a_writer_that_resumes_after_its_note_was_taken_over_commits_nothing(
    lake: Path, tmp_path: Path
) -> None:
    stalled, note = _stall(lake, "before-commit")
    try:
        results = _race(lake, tmp_path, 2, note)
    finally:
        stalled.send_signal(signal.SIGCONT)
        out, err = stalled.communicate(timeout=300)
    assert stalled.returncode == 0, err.decode()[-3000:]
    refused = json.loads(out.decode().strip().splitlines()[-1])["error"]
    assert "pending note was taken over by another run" in refused and "nothing of this run" in refused
    assert [r["took_over"] for r in results if r["took_over"] is not None] == [note["token"]]
    assert Lake(lake).version == 2 and _ids(lake, "picks") == ["base", "w0", "w1"]
    assert _ids(lake, "scenes") == ["base"]
    _whole(lake)


def test_a_note_that_is_no_json_is_taken_over_at_once_and_a_lease_must_be_positive(lake: Path) -> None:
    storage.write_bytes(lake / PENDING_FILE, b"\x00 not a note")
    with transaction(lake, app_id="after garbage", wait_s=0) as tx:
        tx.add("picks", [data_file(lake, "picks", "g")])
    assert tx.took_over == UNREADABLE_NOTE and tx.version == 1  # no lease to wait for
    assert _ids(lake, "picks") == ["base", "g"]
    _whole(lake)
    refused = pytest.raises(ConfigError, match=r"^lease_s=0, wait_s=120.0: the lease must be over 0 s")
    with refused, transaction(lake, app_id="no lease", lease_s=0):
        pass
