"""One writer at a time, readers never wait: while another process holds the lake's lock, ``lake
repair`` (a writer) exits 3 and changes nothing, and every reader answers at once."""

from __future__ import annotations

import functools
import shutil
import threading
from typing import TYPE_CHECKING, TypeVar

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_LOCKED, EXIT_OK
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.check import check_lake
from pickeval.lake.layout import DAMAGED, part_files
from pickeval.lake.manifest import Manifest
from pickeval.schemas.lake import TABLES
from tests.support.cell_logs import any_size_map, write_cell_log
from tests.support.lock import HOLDER, lock_held_elsewhere

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

T = TypeVar("T")
runner = CliRunner()
SCENES = 3
AT_ONCE_S = 30.0  # a reader that waited for the lock would wait for the holder: 120 s


@pytest.fixture(scope="module")
def ingested(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("locked")
    write_cell_log(root / "logs" / "cell-a" / "bag", scenes=SCENES)
    ingest([root / "logs"], root / "lake", options=IngestOptions(topic_map=any_size_map(), workers=1))
    return root / "lake"


@pytest.fixture
def lake(ingested: Path, tmp_path: Path) -> Path:
    return shutil.copytree(ingested, tmp_path / "lake")


def _damage_a_part_file(lake: Path) -> Path:
    (path,) = part_files(lake, "picks")
    path.write_bytes(path.read_bytes()[:100])
    return path


def _error_line(output: str) -> str:
    errors = [line for line in output.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "Traceback" not in output, output
    return errors[0]


def test_lake_repair_exits_3_and_changes_nothing_while_another_run_holds_the_lock(lake: Path) -> None:
    damaged = _damage_a_part_file(lake)
    manifest_before = [e.row() for e in Manifest.load(lake).entries]
    with lock_held_elsewhere(lake):
        result = runner.invoke(app, ["lake", "repair", "--lake", str(lake)])
        assert result.exit_code == EXIT_LOCKED, result.output
        assert f"the lake is locked by {HOLDER}" in _error_line(result.output)
    assert damaged.exists() and not (lake / DAMAGED).exists()  # nothing was set aside ...
    assert [e.row() for e in Manifest.load(lake).entries] == manifest_before  # ... nor marked damaged
    result = runner.invoke(app, ["lake", "repair", "--lake", str(lake), "--no-reingest"])
    assert result.exit_code == EXIT_OK, result.output  # the lock went with its holder
    assert not damaged.exists() and (lake / DAMAGED / damaged.relative_to(lake)).exists()


def _answers_at_once(read: Callable[[], T]) -> T:
    """What ``read`` returns, or a test failure when it raised or had not returned after `AT_ONCE_S`."""
    out: list[T] = []
    failed: list[BaseException] = []

    def run() -> None:
        try:
            out.append(read())
        except BaseException as err:  # handed to the test thread below
            failed.append(err)

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(AT_ONCE_S)
    if failed:
        raise failed[0]
    assert out, f"{read} still waiting after {AT_ONCE_S} s: a reader must never wait for the writer lock"
    return out[0]


def test_readers_answer_at_once_while_a_writer_holds_the_lock(lake: Path) -> None:
    with lock_held_elsewhere(lake):
        store = Lake.open(lake)
        for table in TABLES:
            _answers_at_once(functools.partial(store.table, table))
        assert _answers_at_once(lambda: store.table("picks").num_rows) == SCENES
        scene_ids = store.table("scenes", columns=["scene_id"])["scene_id"].to_pylist()
        assert len(_answers_at_once(lambda: store.scene_images().load(scene_ids))) == SCENES
        assert _answers_at_once(lambda: store.scan("scenes").collect().height) == SCENES
        assert _answers_at_once(lambda: check_lake(lake).ok) is True
        query = ["sql", "SELECT count(*) AS n FROM picks", "--lake", str(lake)]
        sql = _answers_at_once(lambda: runner.invoke(app, query))
        assert sql.exit_code == EXIT_OK and str(SCENES) in sql.output, sql.output
        check = _answers_at_once(lambda: runner.invoke(app, ["lake", "check", "--lake", str(lake)]))
        assert check.exit_code == EXIT_OK, check.output
        _damage_a_part_file(lake)
        check = _answers_at_once(lambda: runner.invoke(app, ["lake", "check", "--lake", str(lake)]))
        assert check.exit_code == EXIT_FAILED, check.output
