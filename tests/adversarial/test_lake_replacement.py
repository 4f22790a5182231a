"""Threats: one scene in two sources, a changed source whose replacement is interrupted, and a good
source replaced by a damaged copy (items 3-5 of the review).

Guarantees:
- the same scene from two sources (two recorders, a truncated copy beside the full file, a split file
  ingested alone and later its bag) is kept once,
  from the first source committed; the others quarantine it as a duplicate, with real sub-second
  stamps, and every later source is still ingested;
- a replacement commits the new rows before the old ones leave: killed at any point, the lake shows
  one whole version, and after the original file is restored a rerun brings back all its rows;
- a damaged read never replaces more rows with fewer unless ``--force``: the good rows stay and the
  damaged file is recorded as ``held``;
- a full disk (on S3 also a bucket that refuses an upload) fails the source with one line, the lake
  keeps what it had, and the next run reads it.

Each on local disk and on S3 (`tests.support.lake_root`).
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, Manifest, transaction
from pickeval.lake import storage as lake_storage
from pickeval.lake.manifest import HELD, OK, SUPERSEDED
from pickeval.schemas.lake import scene_key
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

    from tests.support.lake_root import LakeRoot

OPTIONS = IngestOptions(topic_map=any_size_map())
STAMP = START_NS + 987_654_321  # sub-second: nanosecond timestamps that Python cannot hold


def _scenes(lake: Path) -> set[str]:
    return set(Lake(lake).table("scenes", columns=["scene_id"])["scene_id"].to_pylist())


def _count(lake: Path, table: str) -> int:
    rows: int = Lake(lake).table(table).num_rows
    return rows


def test_the_same_scenes_from_two_recorders_are_kept_once(lake_root: LakeRoot) -> None:
    logs, lake = lake_root.scratch / "logs", lake_root.lake
    mcap = write_cell_log(logs / "a-mcap" / "bag", scenes=4, start_ns=STAMP)
    write_cell_log(logs / "b-ros1" / "bag.bag", fmt="ros1", scenes=4, start_ns=STAMP)
    write_cell_log(logs / "c-later" / "bag", scenes=2, start_ns=STAMP + 10**12)
    report = ingest([logs], lake, options=OPTIONS)
    assert [r.status for r in report.results] == ["ok", "ok", "ok"]
    assert _scenes(lake) == {scene_key("cell-t", s) for s in mcap.scene_stamps} | {
        scene_key("cell-t", STAMP + 10**12 + k * 3 * 10**9) for k in range(2)
    }
    assert _count(lake, "picks") == 6
    quarantine = Lake(lake).table("quarantine", columns=["kind", "stamp_ns", "reason"]).to_pylist()
    duplicates = [q for q in quarantine if q["kind"] == "duplicate_scene"]
    assert sorted(q["stamp_ns"] for q in duplicates) == sorted(mcap.scene_stamps)
    assert all("already in the lake from" in q["reason"] for q in duplicates)
    again = ingest([logs], lake, options=OPTIONS)
    assert [r.status for r in again.results] == ["skipped"] * 3


def test_a_truncated_copy_beside_the_full_file_is_cut_to_nothing_new(lake_root: LakeRoot) -> None:
    logs, lake = lake_root.scratch / "logs", lake_root.lake
    full = write_cell_log(logs / "full" / "bag", scenes=6, start_ns=STAMP)
    mcap = next((logs / "full" / "bag").glob("*.mcap"))
    cut = logs / "cut" / "copy.mcap"
    cut.parent.mkdir(parents=True)
    cut.write_bytes(mcap.read_bytes()[: mcap.stat().st_size * 2 // 3])
    report = ingest([logs / "full", logs / "cut"], lake, options=OPTIONS)
    assert [r.status for r in report.results] == ["ok", "partial"]
    assert _scenes(lake) == {scene_key("cell-t", s) for s in full.scene_stamps}
    assert _count(lake, "picks") == 6


class _Killed(BaseException):
    """Stands for a kill: nothing after the chosen point of the commit runs."""


def _changed_in_place(root: LakeRoot) -> tuple[Path, Path, Path]:
    """A bag ingested, kept aside, then replaced in place by another recording of 3 other scenes."""
    logs, lake, kept = root.scratch / "logs", root.lake, root.scratch / "kept"
    write_cell_log(logs / "cell" / "bag", scenes=4, start_ns=STAMP)
    ingest([logs], lake, options=OPTIONS)
    shutil.copytree(logs / "cell" / "bag", kept)
    shutil.rmtree(logs / "cell" / "bag")
    write_cell_log(logs / "cell" / "bag", scenes=3, start_ns=STAMP + 10**12)
    return logs, lake, kept


@pytest.mark.parametrize("point", ["before-the-manifest", "after-the-manifest"])
def test_an_interrupted_replacement_loses_nothing(
    lake_root: LakeRoot, monkeypatch: pytest.MonkeyPatch, point: str
) -> None:
    logs, lake, kept = _changed_in_place(lake_root)
    old = _scenes(lake)
    assert len(old) == 4
    with monkeypatch.context() as patch:
        if point == "before-the-manifest":  # every table committed, the manifest not

            def killed_manifest(*_: object) -> None:
                raise _Killed

            patch.setattr(transaction.Transaction, "_commit_manifest", killed_manifest)
        else:  # the manifest committed, nothing after it done
            made = transaction.Transaction.commit

            def killed_after(self: transaction.Transaction) -> object:
                made(self)
                raise _Killed

            patch.setattr(transaction.Transaction, "commit", killed_after)
        with pytest.raises(_Killed):
            ingest([logs], lake, options=OPTIONS)
    # Readers see one whole version, never a mix and never nothing.
    now = _scenes(lake)
    assert now == old if point == "before-the-manifest" else len(now) == 3
    assert _count(lake, "picks") == len(now)
    # The original file comes back; the next run restores all of its rows.
    shutil.rmtree(logs / "cell" / "bag")
    shutil.copytree(kept, logs / "cell" / "bag")  # the same bytes: the first ingest's source id
    report = ingest([logs], lake, options=OPTIONS)
    assert _scenes(lake) == old
    assert _count(lake, "picks") == 4
    assert _count(lake, "candidates") == 4 * 3
    assert [r.status for r in report.results] in (["ok"], ["skipped"])


def test_a_damaged_copy_does_not_replace_the_good_rows(lake_root: LakeRoot) -> None:
    logs, lake = lake_root.scratch / "logs", lake_root.lake
    write_cell_log(logs / "cell" / "bag", scenes=6, start_ns=STAMP)
    ingest([logs], lake, options=OPTIONS)
    good = _scenes(lake)
    (storage,) = (logs / "cell" / "bag").glob("*.mcap")
    storage.write_bytes(storage.read_bytes()[: storage.stat().st_size // 2])  # truncated in place
    report = ingest([logs], lake, options=OPTIONS)
    (result,) = report.results
    assert result.status == HELD
    assert "earlier rows are kept" in result.message and "--force" in result.message
    assert _scenes(lake) == good
    statuses = sorted(e.status for e in Manifest.load(lake).entries)
    assert statuses == sorted([OK, HELD])
    # A routine rerun leaves it at that, without reading the file again.
    (again,) = ingest([logs], lake, options=OPTIONS).results
    assert again.status == "skipped" and "held back" in again.message
    # --force replaces the rows with what can be read now.
    (forced,) = ingest([logs], lake, options=IngestOptions(topic_map=any_size_map(), force=True)).results
    assert forced.status == "partial"
    assert 0 < len(_scenes(lake)) < len(good)
    assert SUPERSEDED in {e.status for e in Manifest.load(lake).entries}


def test_a_split_file_ingested_alone_and_later_its_bag(lake_root: LakeRoot) -> None:
    from pickeval.sim import fleet_configs, load_cell_config, simulate

    (config,) = fleet_configs([load_cell_config("item-cell.toml")], cells=1)
    simulate([config], lake_root.scratch / "logs", scenes=8, split_size_mb=2.0)
    (bag,) = (p for p in (lake_root.scratch / "logs").rglob("metadata.yaml"))
    pieces = sorted(bag.parent.glob("*.mcap"))
    assert len(pieces) >= 2, "the bag was not split"
    lake = lake_root.lake
    (alone,) = ingest([pieces[0]], lake).results
    assert alone.status in ("ok", "partial")
    first = _scenes(lake)
    assert 0 < len(first) < 8
    (whole,) = ingest([bag.parent], lake).results
    assert whole.status in ("ok", "partial")
    assert len(_scenes(lake)) == 8 and first <= _scenes(lake)
    assert _count(lake, "picks") == 8
    kinds = Lake(lake).table("quarantine", columns=["kind"])["kind"].to_pylist()
    assert kinds.count("duplicate_scene") == len(first)


def test_a_full_disk_or_a_refused_upload_fails_the_source_with_one_line_and_keeps_the_lake(
    lake_root: LakeRoot, monkeypatch: pytest.MonkeyPatch
) -> None:
    import errno

    from pickeval.lake import parquet

    logs, lake = lake_root.scratch / "logs", lake_root.lake
    write_cell_log(logs / "a" / "bag", scenes=3, start_ns=STAMP)
    ingest([logs], lake, options=OPTIONS)
    before = _scenes(lake)
    write_cell_log(logs / "b" / "bag", scenes=3, start_ns=STAMP + 10**12)

    def full(self: parquet.PartWriter, key: tuple[str, str, str]) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as patch:  # (undo() would undo the S3 environment too)
        patch.setattr(parquet.PartWriter, "_write", full)
        report = ingest([logs], lake, options=OPTIONS)
    by_status = sorted((r.status, r.message) for r in report.results)
    assert by_status[0][0] == "failed" and "No space left on device" in by_status[0][1]
    assert "\n" not in by_status[0][1]
    assert _scenes(lake) == before
    if lake_root.remote:  # the bucket's own refusal: an upload denied (a policy, a quota)

        def denied(local: Path, path: Path) -> None:
            raise OSError(f"When uploading part for key '{path}': AWS Error ACCESS_DENIED: Access Denied")

        with monkeypatch.context() as patch:
            patch.setattr(lake_storage, "upload", denied)
            (failed,) = (r for r in ingest([logs], lake, options=OPTIONS).results if r.status != "skipped")
        assert failed.status == "failed" and "cannot be uploaded to the lake" in failed.message
        assert "ACCESS_DENIED" in failed.message and "\n" not in failed.message
        assert _scenes(lake) == before and lake_root.outside_rows("scenes") == len(before)
    again = ingest([logs], lake, options=OPTIONS)  # space again: the failed source is read
    assert sorted(r.status for r in again.results) == ["ok", "skipped"]
    assert len(_scenes(lake)) == 6
