"""``pickeval lake check`` and ``lake repair`` on a lake on S3 (moto's server on loopback): a missing or
damaged data object and a damaged Delta log entry are named as on disk; ``repair`` sets damaged
objects aside under ``_damaged/`` (a copy, then the delete: S3 has no rename), takes their sources
out of the lake in one commit, re-ingests them from their ``s3://`` logs, and holds the lake through
its pending note meanwhile. ``lake migrate`` has nothing to convert there (format 4 was local only)."""

from __future__ import annotations

import json
import os
import socket
import threading
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_OK, EXIT_USAGE, LakeError
from pickeval.ingest.pipeline import ingest
from pickeval.lake import Lake, storage
from pickeval.lake.check import check_lake, repair_lake
from pickeval.lake.delta import LOG_FOLDER, log_entry
from pickeval.lake.layout import DAMAGED, MANIFEST_FILE, source_of
from pickeval.lake.manifest import DAMAGED as DAMAGED_STATUS
from pickeval.lake.transaction import PENDING_FILE
from tests.support.cell_logs import START_NS, write_cell_log
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available, upload_tree

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)]

runner = CliRunner()
CELL = "/warehouse/cell 1"  # a partition value that percent-encoding changes: '/' and ' '


@pytest.fixture(scope="module")
def local_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("s3-check") / "logs"
    write_cell_log(root / "a" / "bag", scenes=3, cell_id=CELL)
    write_cell_log(root / "b" / "bag", scenes=2, start_ns=START_NS + 10**12)
    return root


@pytest.fixture
def lake(local_logs: Path, s3_env: S3Env) -> Path:
    """Two sources' logs uploaded to S3 and ingested from there into a lake on S3."""
    upload_tree(local_logs, s3_env.uri("logs"))
    ingest([s3_env.uri("logs")], s3_env.uri("lake"))
    return Path(s3_env.uri("lake"))


def _picks_of(lake: Path, log: str) -> Path:
    store = Lake(lake)
    (source,) = [e.source_id for e in store.manifest.entries if e.path.endswith(f"/{log}/bag")]
    (path,) = [p for p in store.files("picks") if source_of(p) == source]
    return path


def _pick_ids(lake: Path) -> list[str]:
    return sorted(Lake(lake).table("picks", columns=["pick_id"])["pick_id"].to_pylist())


def test_a_missing_object_is_named_and_repair_reingests_its_source_from_s3(lake: Path) -> None:
    before = _pick_ids(lake)
    gone = _picks_of(lake, "a")  # of the source whose partition folder is percent-encoded
    storage.remove(gone)
    check = runner.invoke(app, ["lake", "check", "--lake", storage.uri(lake)])
    assert check.exit_code == EXIT_FAILED, check.output
    reason = f"{storage.uri(gone)}: missing, though the table's Delta log lists it"
    assert f"damaged: {gone.relative_to(lake)}: {reason}" in check.output
    assert f"run `pickeval lake repair --lake {storage.uri(lake)}`" in check.output

    repair = runner.invoke(app, ["lake", "repair", "--lake", storage.uri(lake)])
    assert repair.exit_code == EXIT_OK, repair.output
    assert "re-ingested" in repair.output and "set aside: " not in repair.output  # nothing to move
    assert check_lake(lake).ok
    assert _pick_ids(lake) == before  # read again from its s3:// log
    assert not storage.exists(lake / PENDING_FILE)


def test_a_damaged_object_is_set_aside_and_its_source_taken_out(lake: Path) -> None:
    damaged = _picks_of(lake, "b")
    whole = storage.read_bytes(damaged)
    storage.write_bytes(damaged, whole[:100])  # truncated: no footer
    (item,) = check_lake(lake).damaged
    assert item.path == damaged.relative_to(lake) and item.source_id == source_of(damaged)
    assert item.source_id is not None
    assert "cannot be read as a lake file" in item.reason
    version = Lake(lake).version
    assert version is not None

    report = repair_lake(lake)  # no re-ingest: the library call leaves that to its caller
    aside = lake / DAMAGED / damaged.relative_to(lake)
    assert report.moved == [aside] and storage.read_bytes(aside) == whole[:100]
    assert not storage.exists(damaged)
    assert report.sources_to_reingest == {item.source_id: f"{storage.uri(lake.parent)}/logs/b/bag"}
    store = Lake(lake)
    assert store.version == version + 1
    assert {e.source_id: e.status for e in store.manifest.entries}[item.source_id] == DAMAGED_STATUS
    for table in ("picks", "scenes", "candidates"):  # the source's other files left with it
        assert not [p for p in store.files(table) if source_of(p) == item.source_id], table
    assert check_lake(lake).ok
    # nothing but the set-aside copy was written beside the lake's tables: no folder markers
    listed = [p.relative_to(lake).parts[0] for p in storage.list_files(lake, recursive=True)]
    assert DAMAGED in listed and "" not in {p.name for p in storage.list_files(lake, recursive=True)}


def test_a_damaged_log_entry_is_named_and_repair_refuses_in_one_line(lake: Path) -> None:
    entry = log_entry(lake / "picks", 1)  # the second source's commit of picks
    assert storage.is_file(entry)
    storage.write_bytes(entry, b"{not json\n")
    (item,) = check_lake(lake).damaged
    assert item.path == Path("picks") / LOG_FOLDER and item.source_id is None
    assert "the Delta log cannot be read" in item.reason
    result = runner.invoke(app, ["lake", "repair", "--lake", storage.uri(lake)])
    assert result.exit_code == EXIT_FAILED, result.output
    (line,) = [line for line in result.output.splitlines() if line.startswith("error: ")]
    assert f"{storage.uri(lake / 'picks' / LOG_FOLDER)}: " in line
    assert line.endswith("re-ingest the logs into a new lake (`pickeval ingest LOGS --lake NEW_LAKE`)")
    assert not storage.exists(lake / PENDING_FILE)


def test_repair_holds_the_lake_through_the_pending_note(lake: Path) -> None:
    """While another run's note holds the lake, a repair waits and sets nothing aside; once the note
    is gone it repairs on the snapshot it then reads."""
    damaged = _picks_of(lake, "b")
    storage.write_bytes(damaged, storage.read_bytes(damaged)[:100])
    held = {"app_id": "another run", "token": "t", "expires": time.time() + 600}
    storage.write_bytes(
        lake / PENDING_FILE, json.dumps({**held, "host": socket.gethostname(), "pid": os.getpid()}).encode()
    )
    done: list[object] = []
    repair = threading.Thread(target=lambda: done.append(repair_lake(lake)), daemon=True)
    repair.start()
    repair.join(2.0)
    assert not done and storage.exists(damaged)  # waiting for the note: nothing set aside yet
    assert not storage.exists(lake / DAMAGED / damaged.relative_to(lake))
    storage.remove(lake / PENDING_FILE)
    repair.join(60)
    assert done and not storage.exists(damaged) and check_lake(lake).ok


def test_migrate_on_s3_has_nothing_to_convert_and_refuses_a_copied_format_4_lake(
    lake: Path, s3_env: S3Env, tmp_path: Path
) -> None:
    done = runner.invoke(app, ["lake", "migrate", "--lake", storage.uri(lake)])
    assert done.exit_code == EXIT_OK and "already lake format 5" in done.output, done.output
    old = tmp_path / "format4"
    old.mkdir()
    (old / MANIFEST_FILE).write_bytes(b"a format-4 manifest, copied to S3")
    upload_tree(old, s3_env.uri("old"))
    refused = runner.invoke(app, ["lake", "migrate", "--lake", s3_env.uri("old")])
    assert refused.exit_code == EXIT_USAGE, refused.output
    (line,) = refused.output.strip().splitlines()
    assert "lakes of format 4 were written on local disk only" in line
    assert line.endswith(f"then copy it (`aws s3 sync LOCAL {s3_env.uri('old')}`)")


def test_a_damaged_manifest_log_is_named_by_check(lake: Path) -> None:
    storage.write_bytes(log_entry(lake / "manifest", 1), b"garbage")
    (item,) = check_lake(lake).damaged
    assert item.path == Path("manifest") / LOG_FOLDER
    with pytest.raises(LakeError, match=r"the commit record of that table is lost"):
        repair_lake(lake)
