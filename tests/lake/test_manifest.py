from __future__ import annotations

import errno
import hashlib
import os
import shutil
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pickeval.errors import LakeError
from pickeval.lake.manifest import (
    Manifest,
    ManifestEntry,
    content_hash,
)
from pickeval.lake.snapshot import manifest_file
from pickeval.schemas.version import FORMAT_VERSION_KEY, FormatVersionError

if TYPE_CHECKING:
    from pathlib import Path


def test_a_file_is_keyed_by_the_sha256_of_its_bytes(tmp_path: Path) -> None:
    path = tmp_path / "a.bag"
    path.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 5000)
    sid, size = content_hash([path])
    assert sid == hashlib.sha256(path.read_bytes()).hexdigest()
    assert size == path.stat().st_size


def test_a_bag_directory_is_keyed_by_its_files_and_survives_a_move(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    (bag / "bag_0.mcap").write_bytes(b"x" * 1000)
    sid, size = content_hash([bag])
    assert size == 1000 + len("rosbag2_bagfile_information: {}\n")
    moved = tmp_path / "elsewhere" / "bag"
    shutil.copytree(bag, moved)
    assert content_hash([moved])[0] == sid
    (moved / "bag_0.mcap").write_bytes(b"x" * 999 + b"y")
    changed = content_hash([moved])[0]
    assert changed != sid
    (moved / "bag_0.mcap").rename(moved / "bag_1.mcap")  # same bytes, another name inside the bag
    assert content_hash([moved])[0] != changed


def test_manifest_round_trips_and_replaces_rows_of_the_same_source(tmp_path: Path) -> None:
    manifest = Manifest()
    manifest.record(ManifestEntry("s1", "/logs/a", 10, "ros1", "ok", {"rows": {"picks": 3}}))
    manifest.record(ManifestEntry("s2", "/logs/b", 20, "ros2-mcap", "partial", message="truncated"))
    manifest.record(ManifestEntry("s1", "/logs/a", 10, "ros1", "ok", {"rows": {"picks": 4}}))  # --force
    manifest.supersede("s2", by="s3")
    manifest.save(tmp_path)
    loaded = Manifest.load(tmp_path)
    assert [(e.source_id, e.status) for e in loaded.entries] == [("s2", "superseded"), ("s1", "ok")]
    assert loaded.committed("s1").counts == {"rows": {"picks": 4}}  # type: ignore[union-attr]
    assert loaded.committed_ids() == {"s1"}
    assert loaded.committed_at("/logs/a")[0].reader == "ros1"
    assert not list(tmp_path.glob(".*.tmp"))


def _entries(n: int) -> list[ManifestEntry]:
    return [ManifestEntry(f"s{i}", f"/logs/{i}", i, "ros1", "ok", {"rows": {"picks": i}}) for i in range(n)]


@pytest.mark.parametrize("stop", ["half-way-through-the-rows", "at-the-rename"])
def test_a_manifest_write_that_fails_leaves_the_old_one_whole(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, stop: str
) -> None:
    """The write fails part-way (a full disk after half the rows, or just before the rename): the old
    manifest is still the file on disk, whole and readable, and no temporary file is left."""
    old = Manifest(_entries(4))
    old.save(tmp_path)
    path = manifest_file(tmp_path)
    before = path.read_bytes()
    listing = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    if stop == "half-way-through-the-rows":
        write_rows = pq.ParquetWriter.write_table

        def half_then_full(self: pq.ParquetWriter, table: pa.Table, *args: Any, **kwargs: Any) -> None:
            write_rows(self, table.slice(0, table.num_rows // 2), *args, **kwargs)
            raise OSError(errno.ENOSPC, "No space left on device")

        monkeypatch.setattr(pq.ParquetWriter, "write_table", half_then_full)
    else:

        def no_rename(src: object, dst: object) -> None:
            raise OSError(errno.EIO, "Input/output error")

        monkeypatch.setattr(os, "replace", no_rename)
    with pytest.raises(LakeError, match=r"manifest-00000001-\w+\.parquet: cannot be written .*run again"):
        Manifest(_entries(8)).save(tmp_path)
    monkeypatch.undo()
    assert manifest_file(tmp_path) == path and path.read_bytes() == before
    assert [e.row() for e in Manifest.load(tmp_path).entries] == [e.row() for e in old.entries]
    # no temporary file, no new file, no commit left
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == listing


def test_manifest_of_another_format_version_is_refused(tmp_path: Path) -> None:
    Manifest([ManifestEntry("s1", "/a", 1, "ros1", "ok")]).save(tmp_path)
    path = manifest_file(tmp_path)
    table = pq.read_table(path)
    pq.write_table(table.replace_schema_metadata({FORMAT_VERSION_KEY: b"0"}), path)
    with pytest.raises(FormatVersionError, match="format_version 0"):
        Manifest.load(tmp_path)


def test_an_unknown_status_is_refused() -> None:
    with pytest.raises(LakeError, match="manifest status"):
        ManifestEntry("s1", "/a", 1, "ros1", "done")
