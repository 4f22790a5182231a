"""The snapshot where mutation testing (``make mutation``, target ``commit``) found its tests silent:
the commit stamp a long-lived reader polls, the manifest's file at an older version, which tables a
snapshot has, a manifest without table versions, and the refusals' words (a manifest of two files, a
negative version, a version whose log cannot be read, a format-4 lake, a later lake format)."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pickeval.lake import Lake, delta
from pickeval.lake import transaction as transaction_module
from pickeval.lake.layout import MANIFEST_FILE
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.snapshot import (
    MANIFEST_TABLE,
    NoSuchSnapshotError,
    manifest_file,
    manifest_log_stamp,
    read_snapshot,
)
from pickeval.schemas.lake import MANIFEST, with_format_version
from pickeval.schemas.version import FormatVersionError

if TYPE_CHECKING:
    from pathlib import Path

    from deltalake import DeltaTable

SCHEMA = with_format_version(pa.schema([pa.field("pick_id", pa.string())]))


def _commit_source(lake: Lake, source: str) -> None:
    with lake.transaction(app_id="tests") as tx:
        tx.manifest.record(ManifestEntry(source, f"/logs/{source}", 1, "mcap", "ok"))


def _log_entries(lake: Lake) -> int:
    return sum(1 for _ in (lake.path / MANIFEST_TABLE / delta.LOG_FOLDER).iterdir())


def test_the_commit_stamp_counts_the_manifest_log_s_entries(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    assert manifest_log_stamp(lake.path) == -1  # no commit yet
    stamps = []
    for source in ("s1", "s2", "s3"):
        _commit_source(lake, source)
        stamps.append(manifest_log_stamp(lake.path))
        assert stamps[-1] == _log_entries(lake)
    assert stamps == sorted(set(stamps)) and stamps[0] == 1


def test_the_manifest_file_of_an_older_version_is_that_version_s(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "s1")
    first = manifest_file(lake.path)
    _commit_source(lake, "s2")
    assert manifest_file(lake.path, 0) == first != manifest_file(lake.path)
    assert manifest_file(lake.path) == read_snapshot(lake.path).manifest_path
    assert pq.read_table(manifest_file(lake.path, 0)).column("source_id").to_pylist() == ["s1"]


def test_a_snapshot_has_the_tables_its_commits_wrote(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    path = lake.path / "picks" / "cell_id=c1" / "date=2026-03-02" / "a.parquet"
    write_atomic(pa.table({"pick_id": ["p1"]}, schema=SCHEMA), path, WriteLayout())
    with lake.transaction(app_id="tests") as tx:
        tx.add("picks", [path])
    snapshot = read_snapshot(lake.path)
    assert snapshot.has_table("picks") and not snapshot.has_table("splits")


def test_a_manifest_of_two_files_is_refused_naming_the_check(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "s1")
    root = lake.path / MANIFEST_TABLE
    second = root / "manifest-copy.parquet"
    shutil.copyfile(manifest_file(lake.path), second)
    delta.commit(
        root,
        [delta.add_action(root, second, partitioned=False)],
        schema=with_format_version(MANIFEST),
        partitioned=False,
        app_id="tests damage",
        app_version=1,
        metadata={},
    )
    with pytest.raises(delta.DamagedLogError) as err:
        read_snapshot(lake.path)
    assert str(err.value) == (
        f"{root}: the manifest at version 1 lists 2 files, one expected; "
        "run `pickeval lake check --lake LAKE`"
    )


def test_a_negative_version_is_refused_saying_where_versions_start(tmp_path: Path) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "s1")
    with pytest.raises(NoSuchSnapshotError) as err:
        read_snapshot(lake.path, -1)
    assert (
        str(err.value) == f"{lake.path}: no snapshot -1; lake versions start at 0 (`pickeval lake history`)"
    )


def test_a_format4_lake_is_refused_under_its_path(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    lake.mkdir()
    entry = ManifestEntry("aa", "/logs/a.mcap", 1, "mcap", "ok")
    pq.write_table(
        pa.Table.from_pylist([entry.row()], schema=with_format_version(MANIFEST)), lake / MANIFEST_FILE
    )
    with pytest.raises(FormatVersionError) as err:
        read_snapshot(lake)
    assert str(err.value).startswith(f"{lake}: a lake of format 4 (manifest.parquet)")
    assert read_snapshot(lake, migrating=True).version is None  # the migration starts from nothing


def test_a_version_up_to_the_latest_whose_log_cannot_be_read_is_damage_not_a_missing_snapshot(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    _commit_source(lake, "s1")
    _commit_source(lake, "s2")
    open_table = delta.open_table

    def damaged_at_a_version(root: Path, version: int | None = None) -> DeltaTable:
        if version is not None:
            msg = f"{root}: the Delta log cannot be read at version {version}"
            raise delta.DamagedLogError(msg)
        return open_table(root)

    monkeypatch.setattr(delta, "open_table", damaged_at_a_version)
    for version in (0, 1):
        with pytest.raises(delta.DamagedLogError) as err:
            read_snapshot(lake.path, version)
        assert not isinstance(err.value, NoSuchSnapshotError)
        assert str(err.value).endswith(f"cannot be read at version {version}")
    with pytest.raises(NoSuchSnapshotError) as missing:
        read_snapshot(lake.path, 2)
    assert str(missing.value) == f"{lake.path}: no snapshot 2; the lake's latest is 1"


def test_a_manifest_of_another_lake_format_is_refused_under_the_lake_s_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    with monkeypatch.context() as patch:
        patch.setattr(transaction_module, "LAKE_FORMAT_VERSION", 99)  # as a later pickeval would write
        _commit_source(lake, "s1")
    with pytest.raises(FormatVersionError) as err:
        read_snapshot(lake.path)
    assert str(err.value).startswith(f"{lake.path}: lake format 99, this pickeval reads ")


def test_a_manifest_without_table_versions_reads_as_a_lake_of_no_tables(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    lake = Lake(tmp_path / "lake", create=True)
    with monkeypatch.context() as patch:
        patch.setattr(transaction_module, "TABLE_VERSIONS_KEY", b"another.key")  # another writer's
        _commit_source(lake, "s1")
    snapshot = read_snapshot(lake.path)
    assert snapshot.version == 0 and dict(snapshot.table_versions) == {}
    assert snapshot.manifest.committed_ids() == {"s1"}
