"""An ingest killed with SIGKILL at any step of a commit leaves a lake that a rerun completes exactly.

The run kills itself at a named step (`tests.support.kill_at`), so each case tests the same moment
every time: while a source is staged, after its files moved but before any commit, after its first
table's Delta commit, with every table committed but not the manifest, and after the first commit. Readers
of single tables outside pickeval (polars, pyarrow through delta-rs) see each table as of its own latest
commit; pickeval's readers see the manifest's snapshot, which a rerun's rollback makes every table agree
with again."""

from __future__ import annotations

from typing import TYPE_CHECKING

import polars as pl
import pytest
from deltalake import DeltaTable

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.delta import has_log
from pickeval.lake.layout import STAGING, part_files, source_of
from pickeval.lake.manifest import Manifest
from pickeval.lake.snapshot import MANIFEST_TABLE
from pickeval.lake.transaction import PENDING_FILE
from pickeval.schemas.lake import TABLES
from tests.support.cell_logs import START_NS, any_size_map, write_any_size_map, write_cell_log
from tests.support.kill_at import run_killed_at

if TYPE_CHECKING:
    from pathlib import Path

SOURCES, SCENES = 6, 6


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("kill") / "logs"
    for i in range(SOURCES):
        start = START_NS + i * 10**12
        write_cell_log(
            root / f"cell-{i % 2}" / f"bag-{i}", scenes=SCENES, start_ns=start, width=612, height=512
        )
    return root


def _outside_rows(lake: Path, table: str) -> int:
    """Rows of ``table`` as polars and pyarrow read its Delta table, without pickeval (both agree)."""
    root = lake / table
    if not has_log(root):
        return 0
    by_polars = int(pl.scan_delta(str(root)).select(pl.len()).collect().item())
    by_pyarrow = DeltaTable(str(root)).to_pyarrow_dataset().to_table(columns=["source_id"]).num_rows
    assert by_polars == by_pyarrow
    return by_polars


COMMITTED_AT = {
    "staged": 0,
    "parts-moved": 0,
    "table-committed": 0,
    "manifest-committing": 0,
    "first-commit": 1,
}
"""Sources the manifest lists when the run is killed at each step of `tests.support.kill_at`."""


@pytest.mark.slow
@pytest.mark.parametrize("step", list(COMMITTED_AT))
def test_a_killed_ingest_is_completed_by_a_rerun(logs: Path, tmp_path: Path, step: str) -> None:
    lake = tmp_path / "lake"
    topic_map = write_any_size_map(tmp_path / "any-size.toml")
    run_killed_at(
        step, ["ingest", str(logs), "--lake", str(lake), "--topic-map", str(topic_map), "--workers", "2"]
    )
    committed = Manifest.load(lake).committed_ids()
    assert len(committed) == COMMITTED_AT[step]
    if step in ("parts-moved", "table-committed", "manifest-committing"):  # files no snapshot lists
        assert any(source_of(p) not in committed for t in TABLES for p in part_files(lake, t))
        assert (lake / PENDING_FILE).exists() == (step != "parts-moved")
    if step == "manifest-committing":  # the manifest's first file, which no commit lists
        assert len(list((lake / MANIFEST_TABLE).glob("manifest-*.parquet"))) == 1
        assert not has_log(lake / MANIFEST_TABLE)
    # An engine reading one Delta table sees that table's own latest commit, committed rows only: at
    # "manifest-committing" the scenes of the first source are committed to their table (not to the
    # lake's snapshot), before it nothing of that source, whatever files lie in the folder.
    outside = SCENES * (len(committed) + (step == "manifest-committing"))
    assert _outside_rows(lake, "scenes") == outside
    # whatever is visible to pickeval's readers is whole: committed sources only, each file readable
    for table in TABLES:
        Lake(lake).table(table)  # raises on a half-written file
    scenes_now = Lake(lake).table("scenes")
    assert set(scenes_now["source_id"].to_pylist()) <= committed
    assert scenes_now.num_rows == len(committed) * SCENES

    report = ingest([logs], lake, options=IngestOptions(topic_map=any_size_map(), workers=2))
    assert sorted(r.status for r in report.results) == ["ok"] * (SOURCES - len(committed)) + [
        "skipped"
    ] * len(committed)
    scenes = Lake(lake).table("scenes")
    assert scenes.num_rows == SOURCES * SCENES
    assert len(set(scenes["scene_id"].to_pylist())) == SOURCES * SCENES  # no duplicates
    picks = Lake(lake).table("picks")
    assert picks.num_rows == SOURCES * SCENES and len(set(picks["pick_id"].to_pylist())) == picks.num_rows
    assert Lake(lake).table("scene_images").num_rows == SOURCES * SCENES
    assert Lake(lake).table("candidates").num_rows == SOURCES * SCENES * 3
    assert Lake(lake).table("quarantine").num_rows == 0
    assert _outside_rows(lake, "scenes") == SOURCES * SCENES  # the cut commit rolled back, none twice
    assert _outside_rows(lake, "picks") == SOURCES * SCENES
    final = Manifest.load(lake).committed_ids()
    assert len(final) == SOURCES
    assert not (lake / STAGING).exists() and not (lake / PENDING_FILE).exists()
    for table in TABLES:  # no leftover file of an uncommitted source
        assert {source_of(p) for p in part_files(lake, table)} <= final
    assert not list(lake.rglob("*.tmp"))
