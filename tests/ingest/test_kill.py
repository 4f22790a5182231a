"""An ingest killed with SIGKILL at any step of a commit leaves a lake that a rerun completes exactly.

The run kills itself at a named step (`tests.support.kill_at`), so each case tests the same moment
every time: while a source is staged, after its files moved but before its manifest row, with the new
manifest written but not renamed, and after the first commit."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.layout import MANIFEST_FILE, STAGING, part_files, source_of
from pickeval.lake.manifest import Manifest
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


COMMITTED_AT = {"staged": 0, "parts-moved": 0, "manifest-renaming": 0, "first-commit": 1}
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
    if step == "parts-moved":  # files of a source the manifest does not list: invisible, then removed
        assert any(source_of(p) not in committed for t in TABLES for p in part_files(lake, t))
    if step == "manifest-renaming":
        assert list(lake.glob(f".{MANIFEST_FILE}*.tmp")), "the new manifest's temporary file"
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
    final = Manifest.load(lake).committed_ids()
    assert len(final) == SOURCES
    assert not (lake / STAGING).exists()
    for table in TABLES:  # no leftover file of an uncommitted source
        assert {source_of(p) for p in part_files(lake, table)} <= final
    assert not list(lake.rglob("*.tmp"))
