"""An ingest killed with SIGKILL at any step of a commit leaves a lake that a rerun completes exactly,
on local disk and on S3 (`tests.support.lake_root`).

The run kills itself at a named step (`tests.support.kill_at`), so each case tests the same moment
every time: while a source is staged (S3: while its upload is cut), after its files moved (S3:
uploaded) but before any commit, with the pending note claimed (S3) or written, after its first
table's Delta commit, with every table committed but not the manifest, with the manifest committed
but the note left, and after the first commit. The steps inside a commit are also reached in the
run's second transaction, on a lake whose snapshot a rollback must go back to. Readers of single
tables outside pickeval (polars, delta-rs) see each table as of its own latest commit, committed rows
only; pickeval's readers see the manifest's snapshot, which a rerun's rollback makes every table
agree with again. After the rerun the lake holds the rows of a run that was never killed, and a
vacuum leaves exactly the files its snapshot lists."""

from __future__ import annotations

from typing import TYPE_CHECKING

import polars as pl
import pytest
from deltalake import DeltaTable

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, storage
from pickeval.lake.delta import LOG_FOLDER, has_log
from pickeval.lake.layout import STAGING, source_of
from pickeval.lake.manifest import Manifest
from pickeval.lake.snapshot import MANIFEST_TABLE
from pickeval.lake.transaction import PENDING_FILE
from pickeval.lake.vacuum import vacuum_lake
from pickeval.schemas.lake import TABLES
from tests.support.cell_logs import START_NS, any_size_map, write_any_size_map, write_cell_log
from tests.support.kill_at import IN_COMMIT, S3_ONLY, run_killed_at

if TYPE_CHECKING:
    from pathlib import Path

    from tests.support.lake_root import LakeRoot

SOURCES, SCENES = 2, 3  # two workers: a source in flight beside the one a kill cuts
OPTIONS = IngestOptions(topic_map=any_size_map(), workers=2)


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("kill") / "logs"
    for i in range(SOURCES):
        start = START_NS + i * 10**12
        write_cell_log(root / f"cell-{i % 2}" / f"bag-{i}", scenes=SCENES, start_ns=start)
    return root


@pytest.fixture(scope="module")
def uninterrupted(logs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The lake of the same logs ingested by a run that was never killed."""
    lake = tmp_path_factory.mktemp("kill-never") / "lake"
    ingest([logs], lake, options=OPTIONS)
    return lake


def _rows(lake: Path, table: str) -> list[dict[str, object]]:
    rows = Lake(lake).table(table).to_pylist()
    return sorted(rows, key=lambda r: (str(r.get("scene_id")), str(r.get("candidate_index")), str(r)))


def _read_outside(root: LakeRoot, table: str) -> None:
    """Every row of every file that ``table``'s Delta log lists, read by polars and delta-rs (a
    listed file that is missing or half-written raises)."""
    uri, options = storage.uri(root.lake / table), storage.delta_options(root.lake / table)
    if not DeltaTable.is_deltatable(uri, storage_options=options):
        return
    frame = pl.scan_delta(uri, storage_options=options).collect()
    rows = DeltaTable(uri, storage_options=options).to_pyarrow_dataset().to_table()
    assert frame.height == rows.num_rows, table


def _data_files(root: LakeRoot, table: str) -> set[Path]:
    """The Parquet files in ``table``'s partition folders, committed or not."""
    folder = root.lake / table
    return {p for p in root.files(folder) if p.suffix == ".parquet" and LOG_FOLDER not in p.parts}


COMMITTED_AT = {
    "staged": 0,
    "upload-cut": 0,
    "parts-moved": 0,
    "note-claimed": 0,
    "note-written": 0,
    "table-committed": 0,
    "manifest-committing": 0,
    "manifest-committed": 1,
    "first-commit": 1,
}
"""Sources the manifest lists when the run is killed at each step of its first transaction."""
NOTE_LEFT = {"note-claimed", "note-written", "table-committed", "manifest-committing", "manifest-committed"}
"""Steps that leave the pending note (on S3 also "parts-moved": a transaction claims it first)."""
CASES = [(step, 1) for step in COMMITTED_AT if step not in ("note-written", "manifest-committed")] + [
    (step, 2) for step in IN_COMMIT
]
"""Every step in the run's first transaction, and the steps inside a commit in its second too
(note-written and manifest-committed in the second only), where a rollback goes back to
the versions a snapshot records, not to no table."""


@pytest.mark.slow
@pytest.mark.parametrize(("step", "nth"), CASES)
def test_a_killed_ingest_is_completed_by_a_rerun(
    logs: Path, uninterrupted: Path, lake_root: LakeRoot, step: str, nth: int
) -> None:
    if step in S3_ONLY and not lake_root.remote:
        pytest.skip(f"{step}: a step of a lake on S3 alone (`tests.support.kill_at.S3_ONLY`)")
    lake = lake_root.lake
    topic_map = write_any_size_map(lake_root.scratch / "any-size.toml")
    args = ["ingest", str(logs), "--lake", lake_root.arg, "--topic-map", str(topic_map), "--workers", "2"]
    run_killed_at(step, args, nth=nth)
    committed = Manifest.load(lake).committed_ids()
    assert len(committed) == COMMITTED_AT[step] + nth - 1
    uncommitted = [p for t in TABLES for p in _data_files(lake_root, t) if source_of(p) not in committed]
    if step in ("parts-moved", "note-written", "table-committed", "manifest-committing"):
        assert uncommitted  # files that no snapshot lists
    left = NOTE_LEFT | ({"parts-moved"} if lake_root.remote else set())
    assert storage.exists(lake / PENDING_FILE) == (step in left)
    if step == "manifest-committing":  # the manifest's new file, which no commit lists
        manifests = [p for p in lake_root.files(lake / MANIFEST_TABLE) if p.name.startswith("manifest-")]
        assert len(manifests) == nth
        assert has_log(lake / MANIFEST_TABLE) == (nth > 1)
    # An engine reading one Delta table sees that table's own latest commit, committed rows only: at
    # "manifest-committing" the scenes of the cut source are committed to their table (not to the
    # lake's snapshot), before it nothing of that source, whatever files lie in the folder.
    outside = SCENES * (len(committed) + (step == "manifest-committing"))
    assert lake_root.outside_rows("scenes") == outside
    # whatever is visible to pickeval's readers is whole: committed sources only, each file readable
    for table in TABLES:
        Lake(lake).table(table)  # raises on a half-written file
        _read_outside(lake_root, table)  # so do polars and delta-rs
    scenes_now = Lake(lake).table("scenes")
    assert set(scenes_now["source_id"].to_pylist()) <= committed
    assert scenes_now.num_rows == len(committed) * SCENES

    report = ingest([logs], lake, options=OPTIONS)
    assert sorted(r.status for r in report.results) == ["ok"] * (SOURCES - len(committed)) + [
        "skipped"
    ] * len(committed)
    for table in TABLES:  # the rows of a run that was never killed, none twice
        assert _rows(lake, table) == _rows(uninterrupted, table), table
    assert lake_root.outside_rows("scenes") == SOURCES * SCENES  # the cut commit rolled back
    assert lake_root.outside_rows("picks") == SOURCES * SCENES
    final = Manifest.load(lake).committed_ids()
    assert len(final) == SOURCES
    # A rerun that had nothing left to commit leaves a note of the killed run's for the next
    # transaction to take over (the vacuum's, below): the note is not the commit record.
    idle = len(committed) == SOURCES
    assert not storage.exists(lake / STAGING)
    assert storage.exists(lake / PENDING_FILE) == (idle and step in left)
    for table in TABLES:  # no leftover file of an uncommitted source
        assert {source_of(p) for p in _data_files(lake_root, table)} <= final
    assert not [p for p in lake_root.files() if p.name.endswith(".tmp")]
    # What the killed run left and no commit lists, a vacuum deletes; nothing the snapshot lists.
    vacuum_lake(lake, retain_hours=0, apply=True)
    assert not storage.exists(lake / PENDING_FILE)
    for table in TABLES:
        assert _data_files(lake_root, table) == set(Lake(lake).files(table)), table
    assert Lake(lake).table("picks").num_rows == SOURCES * SCENES
