"""The manifest's fields, lookups and refusals, pinned where mutation testing (``make mutation``) found
that a changed line passed every other test: a field lost on the round trip, a lookup that matches on
either condition, a source id computed another way (it is persisted: changing it re-ingests every
source of every lake)."""

from __future__ import annotations

import hashlib
import json
import os
from datetime import UTC, datetime
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from deltalake import DeltaTable

from pickeval.errors import LakeError
from pickeval.lake.manifest import Manifest, ManifestEntry, SourceStatus, content_hash, source_files
from pickeval.lake.snapshot import MANIFEST_TABLE, manifest_file

if TYPE_CHECKING:
    from pathlib import Path

STAMP = datetime(2026, 3, 2, 6, 0, 11, 123456, tzinfo=UTC)


def _entry(source_id: str, path: str, status: str, **kw: object) -> ManifestEntry:
    return ManifestEntry(source_id, path, 10, "ros1", status, **kw)  # type: ignore[arg-type]


def test_every_field_survives_the_round_trip(tmp_path: Path) -> None:
    entry = ManifestEntry(
        "s1", "/logs/a.bag", 12345, "ros1", "partial", {"rows": {"picks": 3, "attempts": 4}},
        message="truncated at byte 99", ingested_at=STAMP, pickeval_version="9.8.7",
    )  # fmt: skip
    Manifest([entry]).save(tmp_path)
    (loaded,) = Manifest.load(tmp_path).entries
    assert loaded == entry
    assert loaded.ingested_at == STAMP


def test_counts_are_stored_as_canonical_json(tmp_path: Path) -> None:
    """Sorted keys: the same counts give the same bytes, whatever order the ingest filled them in."""
    Manifest([_entry("s1", "/a", "ok", counts={"zeta": 1, "alpha": {"b": 2, "a": 1}})]).save(tmp_path)
    (text,) = pq.read_table(manifest_file(tmp_path)).column("counts").to_pylist()
    assert text == '{"alpha": {"a": 1, "b": 2}, "zeta": 1}'


def test_a_manifest_row_without_counts_loads_as_empty_counts(tmp_path: Path) -> None:
    Manifest([_entry("s1", "/a", "failed")]).save(tmp_path)
    row = _entry("s1", "/a", "failed").row() | {"counts": None}
    path = manifest_file(tmp_path)
    table = pa.Table.from_pylist([row], schema=pq.read_schema(path))  # its lake metadata kept
    pq.write_table(table, path)
    (loaded,) = Manifest.load(tmp_path).entries
    assert loaded.counts == {}


def test_the_status_becomes_the_enum_and_a_refusal_lists_the_allowed_ones() -> None:
    assert _entry("s1", "/a", "held").status is SourceStatus.HELD
    with pytest.raises(LakeError) as err:
        _entry("s1", "/a", "done")
    assert str(err.value) == (
        "manifest status must be one of ok, partial, failed, superseded, held, damaged, got 'done'"
    )


def test_lookups_need_both_the_key_and_a_committed_status() -> None:
    manifest = Manifest(
        [
            _entry("old", "/logs/a", "superseded"),
            _entry("other", "/logs/b", "ok"),
            _entry("failed", "/logs/a", "failed"),
            _entry("new", "/logs/a", "partial"),
        ]
    )
    assert manifest.committed("old") is None  # its key matches, its status does not
    assert manifest.committed("absent") is None  # nothing matches: None, not StopIteration
    assert manifest.committed("new") is manifest.entries[3]
    assert [e.source_id for e in manifest.committed_at("/logs/a")] == ["new"]
    assert manifest.committed_at("/logs/c") == []


def test_a_superseded_row_says_by_which_source() -> None:
    manifest = Manifest([_entry("s1", "/a", "ok"), _entry("s2", "/b", "ok")])
    manifest.supersede("s1", by="s9")
    assert [(e.status, e.message) for e in manifest.entries] == [
        (SourceStatus.SUPERSEDED, "replaced by source s9"),
        (SourceStatus.OK, ""),
    ]


def test_a_failed_write_is_a_lake_error_naming_the_cause(tmp_path: Path) -> None:
    lake = tmp_path / "no-such-lake"  # nothing is created: a typo must not make a lake
    with pytest.raises(LakeError) as err:
        Manifest([_entry("s1", "/a", "ok")]).save(lake)
    assert str(err.value) == (
        f"{lake}: no such lake folder; create it first (`Lake(path, create=True)`, or `pickeval ingest`)"
    )
    assert not lake.exists()


def test_a_bag_directory_hashes_each_relative_name_then_its_bytes(tmp_path: Path) -> None:
    """The source id's recipe, computed here independently: stored ids depend on it."""
    bag = tmp_path / "bag"
    (bag / "sub").mkdir(parents=True)
    (bag / "metadata.yaml").write_bytes(b"m" * 10)
    (bag / "bag_0.mcap").write_bytes(bytes(range(256)) * 9000)  # over one read chunk
    (bag / "sub" / "extra.db3").write_bytes(b"e" * 7)
    expected = hashlib.sha256()
    for name in ("bag_0.mcap", "metadata.yaml", "sub/extra.db3"):
        expected.update(name.encode() + b"\0" + (bag / name).read_bytes())
    assert content_hash([bag]) == (expected.hexdigest(), 10 + 256 * 9000 + 7)


def test_files_in_every_subfolder_count_and_linked_folders_do_not(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    (bag / "a").mkdir(parents=True)
    (bag / "b").mkdir()
    for rel in ("top.mcap", "a/one.mcap", "b/two.mcap"):
        (bag / rel).write_bytes(b"x")
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "big.bin").write_bytes(b"y" * 100)
    (bag / "link").symlink_to(outside, target_is_directory=True)
    (bag / "loop").symlink_to(bag, target_is_directory=True)
    assert [p.relative_to(bag).as_posix() for p in source_files(bag)] == [
        "a/one.mcap",
        "b/two.mcap",
        "top.mcap",
    ]


def test_a_fifo_is_refused_with_its_path(tmp_path: Path) -> None:
    fifo = tmp_path / "cell.bag"
    os.mkfifo(fifo)
    with pytest.raises(OSError, match=r"cell\.bag: not a regular file$"):
        source_files(fifo)


def test_counts_load_as_the_json_that_was_stored(tmp_path: Path) -> None:
    counts = {"rows": {"picks": 2}, "losses": [1, 2]}
    Manifest([_entry("s1", "/a", "ok", counts=counts)]).save(tmp_path)
    (text,) = pq.read_table(manifest_file(tmp_path)).column("counts").to_pylist()
    assert json.loads(text) == counts == Manifest.load(tmp_path).entries[0].counts


def test_a_saved_manifest_is_a_commit_of_its_own_named_in_the_lake_s_history(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    lake.mkdir()
    Manifest([_entry("a" * 64, "/logs/a.bag", "ok")]).save(lake)
    Manifest([_entry("b" * 64, "/logs/b.bag", "failed")]).save(lake, app_id="pickeval repair")
    history = sorted(DeltaTable(str(lake / MANIFEST_TABLE)).history(), key=lambda c: int(c["version"]))
    assert [c["pickeval.operation"] for c in history] == ["pickeval manifest", "pickeval repair"]
    assert [e.source_id for e in Manifest.load(lake).entries] == ["b" * 64]
