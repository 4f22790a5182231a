"""Every commit rename of the lake and of ingest is durable: the file is fsynced before the rename and
its folder after; every Delta commit is fsynced, each table's after the files it adds and the
manifest's (the commit point) after every table's it records."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pyarrow as pa
import pytest

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.delta import LOG_FOLDER, log_entry
from pickeval.lake.durable import make_folder
from pickeval.lake.layout import STAGING
from pickeval.lake.manifest import Manifest, ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.results import write_partitioned
from pickeval.lake.snapshot import MANIFEST_TABLE
from pickeval.lake.transaction import PENDING_FILE
from tests.support.cell_logs import any_size_map, write_cell_log

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="names fsynced descriptors via /proc")

# ("fsync", path) and ("replace", source, target), in the order the calls were made
Calls = list[tuple[str, ...]]


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> Calls:
    """Records every fsync (by the path of its descriptor) and every rename, then does it."""
    made: Calls = []
    fsync, rename = os.fsync, os.replace

    def recording_fsync(fd: int) -> None:
        made.append(("fsync", str(Path(f"/proc/self/fd/{fd}").readlink())))
        fsync(fd)

    def recording_replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        made.append(("replace", os.fspath(src), os.fspath(dst)))
        rename(src, dst)

    monkeypatch.setattr(os, "fsync", recording_fsync)
    monkeypatch.setattr(os, "replace", recording_replace)
    return made


def _commits(made: Calls) -> list[tuple[str, str]]:
    return [(c[1], c[2]) for c in made if c[0] == "replace"]


def _assert_durable(made: Calls, source: str, target: str) -> None:
    """``source`` fsynced before it was renamed onto ``target``, ``target``'s folder fsynced after."""
    at = made.index(("replace", source, target))
    assert ("fsync", source) in made[:at], f"{source} renamed before it was fsynced: {made}"
    assert ("fsync", str(Path(target).parent)) in made[at + 1 :], f"{target}'s folder not fsynced after"


def test_the_manifest_file_is_durable_before_its_commit_and_the_commit_after(
    tmp_path: Path, calls: Calls
) -> None:
    Manifest([ManifestEntry("s1", "/logs/a", 1, "ros1", "ok")]).save(tmp_path)
    manifest = tmp_path / MANIFEST_TABLE
    ((tmp, target),) = [c for c in _commits(calls) if Path(c[1]).parent == manifest]
    assert Path(tmp).parent == manifest and Path(tmp).name.startswith(".")  # beside it: same file system
    _assert_durable(calls, tmp, target)
    entry = ("fsync", str(log_entry(manifest, 0)))
    assert calls.index(entry) > calls.index(("fsync", str(manifest)))  # the commit after its file
    assert calls[calls.index(entry) + 1] == ("fsync", str(manifest / LOG_FOLDER))
    assert not (tmp_path / PENDING_FILE).exists()


def test_a_written_file_and_each_new_folder_are_durable(tmp_path: Path, calls: Calls) -> None:
    path = tmp_path / "t" / "cell_id=c" / "date=d" / "f.parquet"
    write_atomic(pa.table({"x": [1, 2]}), path, WriteLayout())
    ((tmp, target),) = _commits(calls)
    assert target == str(path)
    _assert_durable(calls, tmp, target)
    for new in (path.parent, path.parent.parent, path.parent.parent.parent):  # created, then made durable
        assert ("fsync", str(new.parent)) in calls[: calls.index(("fsync", tmp))]


def test_make_folder_fsyncs_only_the_parents_that_gained_a_folder(tmp_path: Path, calls: Calls) -> None:
    (tmp_path / "a").mkdir()
    make_folder(tmp_path / "a" / "b" / "c")
    assert calls == [("fsync", str(tmp_path / "a")), ("fsync", str(tmp_path / "a" / "b"))]
    calls.clear()
    make_folder(tmp_path / "a" / "b" / "c")
    assert calls == []


def test_result_tables_are_committed_durably(tmp_path: Path, calls: Calls) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    rows = pa.table(
        {"split": ["s", "s"], "pick_id": ["p1", "p2"], "scene_id": ["a", "b"], "role": ["train", "test"],
         "group_key": ["a", "b"], "rule": ["{}", "{}"], "cell_id": ["c", "c"],
         "date": ["2026-01-01", "2026-01-02"]}
    )  # fmt: skip
    written = write_partitioned(lake, "splits", rows, prefix="split-s", key="pick_id")
    files = [
        (tmp, target) for tmp, target in _commits(calls) if Path(target).is_relative_to(lake.path / "splits")
    ]
    assert sorted(target for _, target in files) == sorted(str(p) for p in written)
    for tmp, target in _commits(calls):  # the files, the pending note, the manifest's file
        _assert_durable(calls, tmp, target)
    table_commit = calls.index(("fsync", str(log_entry(lake.path / "splits", 0))))
    assert all(calls.index(("replace", *f)) < table_commit for f in files)  # the files before their commit


def test_an_ingest_commits_every_part_file_durably_before_the_manifest(tmp_path: Path, calls: Calls) -> None:
    write_cell_log(tmp_path / "logs" / "cell-a" / "bag", scenes=2)
    calls.clear()  # the log writer's own renames
    lake = tmp_path / "lake"
    ingest([tmp_path / "logs"], lake, options=IngestOptions(topic_map=any_size_map(), workers=1))
    commits = _commits(calls)
    parts = [(s, t) for s, t in commits if Path(s).is_relative_to(lake / STAGING)]
    assert {Path(t).relative_to(lake).parts[0] for _, t in parts} >= {"scenes", "scene_images", "picks"}
    for source, target in commits:
        _assert_durable(calls, source, target)
    manifest_commit = calls.index(("fsync", str(log_entry(lake / MANIFEST_TABLE, 0))))
    for source, target in parts:  # each part's rename reached the disk before its table's commit
        at = calls.index(("replace", source, target))
        synced = calls.index(("fsync", str(Path(target).parent)), at)
        table = Path(target).relative_to(lake).parts[0]
        table_commit = calls.index(("fsync", str(log_entry(lake / table, 0))))
        assert synced < table_commit < manifest_commit, f"{target} was not on disk before the commits"
    assert Lake(lake).table("picks").num_rows == 2
