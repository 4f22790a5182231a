"""An ingest killed with SIGKILL at any moment leaves a lake that a rerun completes exactly."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from typing import TYPE_CHECKING

import pytest

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.layout import MANIFEST_FILE, STAGING, part_files, source_of
from pickeval.lake.manifest import Manifest
from pickeval.schemas.lake import TABLES
from tests.support.cell_logs import START_NS, any_size_map, write_any_size_map, write_cell_log

if TYPE_CHECKING:
    from collections.abc import Callable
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


def _start(logs: Path, lake: Path, tmp_path: Path) -> subprocess.Popen[bytes]:
    topic_map = write_any_size_map(tmp_path / "any-size.toml")
    command = [sys.executable, "-m", "pickeval.cli", "ingest", str(logs), "--lake", str(lake)]
    command += ["--topic-map", str(topic_map), "--workers", "2"]
    return subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True
    )


def _kill_when(process: subprocess.Popen[bytes], ready: Callable[[], bool], *, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not ready():
        if process.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f"ingest ended before the moment to kill it: {process.stderr.read()!r}")  # type: ignore[union-attr]
        time.sleep(0.002)
    os.killpg(process.pid, signal.SIGKILL)  # the ingest and its workers, as a power cut would
    process.wait()
    while True:  # until the workers are gone too: the rerun must not race a dying worker's writes
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.01)


def _staged(lake: Path) -> bool:
    return any((lake / STAGING).rglob("*.parquet"))


def _first_commit(lake: Path) -> bool:
    return (lake / MANIFEST_FILE).exists()


@pytest.mark.slow
@pytest.mark.parametrize("moment", [_staged, _first_commit], ids=["while-reading", "after-a-commit"])
def test_a_killed_ingest_is_completed_by_a_rerun(
    logs: Path, tmp_path: Path, moment: Callable[[Path], bool]
) -> None:
    lake = tmp_path / "lake"
    process = _start(logs, lake, tmp_path)
    _kill_when(process, lambda: moment(lake))
    assert process.returncode == -signal.SIGKILL
    committed = Manifest.load(lake).committed_ids()
    assert len(committed) < SOURCES, "the kill came too late to test anything"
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
