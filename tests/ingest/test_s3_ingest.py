"""Ingest into a lake on S3 (moto's server on loopback, `tests.support.s3`): the rows of a local
ingest, write-once part names, runs at the same time that commit one after another through the
pending note's conditional PUT (a run killed at each step of its commit, on S3 as on disk:
tests/ingest/test_kill.py)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import polars as pl
import pytest
from deltalake import DeltaTable

from pickeval.ingest.commit import LakeCommitter
from pickeval.ingest.pipeline import IngestOptions, ingest, ingest_source, source_name
from pickeval.ingest.results import SourceResult, SourceTask
from pickeval.lake import Lake, storage
from pickeval.lake.layout import PART_PATTERN, STAGING
from pickeval.lake.transaction import PENDING_FILE
from pickeval.schemas.images import AUTO
from pickeval.schemas.lake import TABLES
from tests.support.cell_logs import START_NS, any_size_map, write_any_size_map, write_cell_log
from tests.support.processes import start_module
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available, upload_tree

if TYPE_CHECKING:
    import subprocess

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)]

SOURCES, SCENES = 3, 4
COMPARED = ("scenes", "picks", "candidates", "segments", "scene_images", "quarantine")


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("s3-ingest") / "logs"
    for i in range(SOURCES):
        write_cell_log(root / f"cell-{i % 2}" / f"bag-{i}", scenes=SCENES, start_ns=START_NS + i * 10**12)
    return root


@pytest.fixture(scope="module")
def local_lake(logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    lake = tmp_path_factory.mktemp("s3-ingest-local") / "lake"
    ingest([logs], lake, options=IngestOptions(topic_map=any_size_map()))
    return lake


def _rows(lake: Path | str, table: str) -> list[dict[str, object]]:
    rows = Lake(lake).table(table)
    key = next(c for c in ("pick_id", "scene_id", "reason") if c in rows.column_names)
    return sorted(rows.to_pylist(), key=lambda r: (str(r[key]), str(r.get("candidate_index"))))


def _same_rows(a: Path | str, b: Path | str) -> None:
    for table in COMPARED:
        assert _rows(a, table) == _rows(b, table), table


def _outside_rows(lake: str, table: str) -> int:
    """Rows of ``table`` as polars and delta-rs read it from S3, without pickeval (both agree)."""
    options = storage.delta_options(Path(lake))
    uri = f"{lake}/{table}"
    if not DeltaTable.is_deltatable(uri, storage_options=options):
        return 0
    by_polars = int(pl.scan_delta(uri, storage_options=options).select(pl.len()).collect().item())
    by_delta = DeltaTable(uri, storage_options=options).to_pyarrow_dataset().count_rows()
    assert by_polars == by_delta
    return by_polars


def _objects(lake: str) -> list[Path]:
    return list(storage.list_files(Path(lake), recursive=True))


def _cli(args: list[str]) -> subprocess.Popen[bytes]:
    return start_module("pickeval.cli", *args)


def test_an_s3_lake_gets_the_rows_of_a_local_ingest(logs: Path, local_lake: Path, s3_env: S3Env) -> None:
    lake = s3_env.uri("lake")
    Lake(lake, create=True).version  # noqa: B018  (this process has used its S3 client before forking)
    report = ingest([logs], lake, options=IngestOptions(topic_map=any_size_map(), workers=2))
    assert [r.status for r in report.results] == ["ok"] * SOURCES
    _same_rows(local_lake, lake)
    assert Lake(lake).version == Lake(local_lake).version
    names = [p.name for t in TABLES for p in Lake(lake).files(t)]
    assert names and all((m := PART_PATTERN.match(n)) and m[2] for n in names)  # write-once names
    assert not [p for p in _objects(lake) if p.name == PENDING_FILE or "_staging" in p.parts]
    assert _outside_rows(lake, "picks") == Lake(local_lake).table("picks").num_rows

    again = ingest([logs], lake, options=IngestOptions(topic_map=any_size_map()))
    assert [r.status for r in again.results] == ["skipped"] * SOURCES
    assert Lake(lake).version == Lake(local_lake).version


def test_a_forced_reingest_on_s3_replaces_the_files_and_keeps_the_old_snapshot(
    logs: Path, local_lake: Path, s3_env: S3Env
) -> None:
    lake = s3_env.uri("lake")
    ingest([logs], lake, options=IngestOptions(topic_map=any_size_map()))
    before = {p for t in TABLES for p in Lake(lake).files(t)}
    version = Lake(lake).version
    assert version is not None
    ingest([logs], lake, options=IngestOptions(topic_map=any_size_map(), force=True))
    after = {p for t in TABLES for p in Lake(lake).files(t)}
    assert before and not before & after  # new objects; none written over
    _same_rows(local_lake, lake)
    assert _rows(Lake(lake, as_of=version).path, "picks") == _rows(lake, "picks")
    assert Lake(lake, as_of=version).files("picks") == sorted(p for p in before if "picks" in p.parts)


def test_two_ingests_of_other_sources_at_once_both_commit(
    logs: Path, local_lake: Path, s3_env: S3Env, tmp_path: Path
) -> None:
    lake = s3_env.uri("lake")
    topic_map = write_any_size_map(tmp_path / "any-size.toml")
    runs = [
        _cli(["ingest", str(logs / "cell-0"), "--lake", lake, "--topic-map", str(topic_map)]),
        _cli(["ingest", str(logs / "cell-1"), "--lake", lake, "--topic-map", str(topic_map)]),
    ]
    for run in runs:
        _, err = run.communicate(timeout=300)
        assert run.returncode == 0, err.decode()
    assert len(Lake(lake).committed_sources()) == SOURCES
    _same_rows(local_lake, lake)
    assert Lake(lake).version == SOURCES - 1  # one lake version per source, none lost or doubled


def test_two_ingests_of_the_same_source_commit_it_once(logs: Path, s3_env: S3Env, tmp_path: Path) -> None:
    lake = s3_env.uri("lake")
    topic_map = write_any_size_map(tmp_path / "any-size.toml")
    one = logs / "cell-1"
    runs = [_cli(["ingest", str(one), "--lake", lake, "--topic-map", str(topic_map)]) for _ in range(2)]
    outputs = []
    for run in runs:
        out, err = run.communicate(timeout=300)
        assert run.returncode == 0, err.decode()
        outputs.append(out.decode() + err.decode())
    assert len(Lake(lake).committed_sources()) == 1
    assert Lake(lake).version == 0
    assert Lake(lake).table("picks").num_rows == SCENES
    summaries = sorted(
        next(line for line in o.splitlines() if line.startswith("1 sources:")) for o in outputs
    )
    assert summaries[0].startswith("1 sources: 0 ingested") and "1 already in the lake" in summaries[0]
    assert summaries[1].startswith("1 sources: 1 ingested"), outputs
    assert sum("another run committed these bytes" in o for o in outputs) <= 1


def _read(log: Path, staging: Path, lake: str) -> SourceResult:
    """``log`` read as an ingest's worker does for a lake on S3: staged in a scratch folder of its
    own (not ``staging``, the driver's), its part files uploaded to ``lake``, nothing committed."""
    task = SourceTask(
        0, (log,), source_name((log,)), staging, any_size_map(), AUTO, frozenset(), lake=Path(lake)
    )
    result = ingest_source(task)
    assert result.staging is None and len(result.uploaded) == len(result.files) > 0
    return result


def _part_objects(lake: str) -> set[Path]:
    return {p for p in _objects(lake) if PART_PATTERN.match(p.name)}


def _second_of_two_commits(lake: str, log_a: Path, log_b: Path, tmp_path: Path) -> SourceResult:
    """Two runs read their logs (each staging in a scratch folder of its own) before either commits;
    the first commits, and what the second's commit gives is returned."""
    store = Lake(lake, create=True)
    first, second = LakeCommitter(store.path), LakeCommitter(store.path)
    a = _read(log_a, tmp_path / "a" / STAGING, lake)
    b = _read(log_b, tmp_path / "b" / STAGING, lake)
    assert first.commit(a).status == "ok"
    return second.commit(b)


def test_a_run_that_commits_after_another_sees_its_scenes(s3_env: S3Env, tmp_path: Path) -> None:
    """Two runs read their sources before either commits (machines side by side): the later commit
    starts from the earlier one's snapshot, so the scenes both logs hold are kept once."""
    lake = s3_env.uri("lake")
    write_cell_log(tmp_path / "a-copy", scenes=4)  # same cell and stamps, other bytes (format)
    write_cell_log(tmp_path / "b-copy.bag", fmt="ros1", scenes=4)
    committed = _second_of_two_commits(lake, tmp_path / "a-copy", tmp_path / "b-copy.bag", tmp_path)
    assert committed.status == "ok" and committed.counts["quarantine"]["duplicate_scene"] == 4
    assert Lake(lake).table("scenes").num_rows == 4 and Lake(lake).table("picks").num_rows == 4
    assert len(Lake(lake).committed_sources()) == 2 and Lake(lake).version == 1
    # the uploaded files that lost their duplicates were written anew, the old objects deleted
    assert _part_objects(lake) == {p for t in TABLES for p in Lake(lake).files(t)}


def test_a_run_that_commits_a_source_another_committed_meanwhile_skips_it(
    s3_env: S3Env, tmp_path: Path
) -> None:
    lake = s3_env.uri("lake")
    write_cell_log(tmp_path / "bag", scenes=3)
    again = _second_of_two_commits(lake, tmp_path / "bag", tmp_path / "bag", tmp_path)
    assert again.status == "skipped" and "already in the lake" in again.message
    assert Lake(lake).version == 0 and Lake(lake).table("picks").num_rows == 3
    assert not (tmp_path / "b").exists()  # the worker staged in a scratch folder of its own
    assert _part_objects(lake) == {p for t in TABLES for p in Lake(lake).files(t)}  # its uploads too


def test_logs_on_s3_ingest_to_the_rows_and_source_ids_of_local_ones(
    logs: Path, local_lake: Path, s3_env: S3Env
) -> None:
    upload_tree(logs, s3_env.uri("logs"))
    lake = s3_env.uri("lake")
    report = ingest([s3_env.uri("logs")], lake, options=IngestOptions(topic_map=any_size_map()))
    assert [r.status for r in report.results] == ["ok"] * SOURCES
    _same_rows(local_lake, lake)  # the same source ids: hashed while downloading as on disk
    paths = sorted(e.path for e in Lake(lake).manifest.entries)
    assert paths == sorted(s3_env.uri("logs", f"cell-{i % 2}", f"bag-{i}") for i in range(SOURCES))
    again = ingest([s3_env.uri("logs", "cell-1")], lake, options=IngestOptions(topic_map=any_size_map()))
    assert [r.status for r in again.results] == ["skipped"]
