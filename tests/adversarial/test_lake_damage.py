"""Threats: a damaged part file, a lake path that is no lake, a lake of another format version, two
writers at once (items 7, 15, 18 and 19 of the review).

Guarantees:
- a damaged lake file stops ingest and features with one line naming the file and the repair;
  ``pickeval lake check`` lists it, ``pickeval lake repair`` sets it aside and re-ingests its source;
- a lake path that is a file, or missing, or a lake of another format version gives one line with
  advice that works (followed here);
- one writer at a time: a second ``ingest`` or ``features`` exits 3; features files a killed run's
  workers wrote after it died are never read (only the driver commits).
"""

from __future__ import annotations

import shutil
import time
from typing import TYPE_CHECKING

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_LOCKED, EXIT_USAGE, LakeLockedError
from pickeval.features import FeatureConfig, compute_features
from pickeval.features.registry import FEATURE_SET_VERSION, FEATURES_SCHEMA
from pickeval.lake import Lake
from pickeval.lake.layout import DAMAGED, LOCK_FILE, part_files
from pickeval.lake.snapshot import manifest_file
from pickeval.schemas.version import FORMAT_VERSION_KEY
from tests.support.cell_logs import START_NS, write_any_size_map, write_cell_log
from tests.support.lock import lock_held_elsewhere

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
CONFIG = FeatureConfig(crop_size=32, padding_px=4, compute_crops=False)


def _logs(root: Path, *, sources: int = 2) -> Path:
    for i in range(sources):
        write_cell_log(root / f"cell-{i}" / "bag", scenes=3, start_ns=START_NS + i * 10**12 + 7)
    return root


def _ingest_cli(logs: Path, lake: Path, tmp_path: Path, *extra: str) -> tuple[int, str]:
    args = [
        "ingest",
        str(logs),
        "--lake",
        str(lake),
        "--topic-map",
        str(write_any_size_map(tmp_path / "map.toml")),
        "--workers",
        "1",
    ]
    result = runner.invoke(app, [*args, *extra])
    return result.exit_code, result.output


def _one_line_error(output: str) -> str:
    errors = [line for line in output.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1, output
    assert "Traceback" not in output
    return errors[0]


def test_a_damaged_part_file_is_named_listed_and_repaired(tmp_path: Path) -> None:
    logs, lake = _logs(tmp_path / "logs"), tmp_path / "lake"
    code, output = _ingest_cli(logs, lake, tmp_path)
    assert code == 0, output
    picks = part_files(lake, "picks")[0]
    picks.write_bytes(picks.read_bytes()[:100])  # truncated: no footer
    _logs(tmp_path / "more", sources=1)
    write_cell_log(tmp_path / "more" / "cell-9" / "bag", scenes=2, start_ns=START_NS + 9 * 10**12)
    code, output = _ingest_cli(tmp_path / "more" / "cell-9", lake, tmp_path)
    line = _one_line_error(output)
    assert code == EXIT_FAILED and picks.name in line and "pickeval lake repair" in line
    features = runner.invoke(app, ["features", "--lake", str(lake), "--no-crops"])
    assert features.exit_code == EXIT_FAILED and picks.name in _one_line_error(features.output)

    check = runner.invoke(app, ["lake", "check", "--lake", str(lake)])
    assert check.exit_code == EXIT_FAILED
    assert f"damaged: {picks.relative_to(lake)}" in check.output

    repair = runner.invoke(app, ["lake", "repair", "--lake", str(lake)])
    assert repair.exit_code == 0, repair.output
    assert (lake / DAMAGED / picks.relative_to(lake)).exists()  # set aside, not deleted
    assert runner.invoke(app, ["lake", "check", "--lake", str(lake)]).exit_code == 0
    assert Lake(lake).table("picks").num_rows == 6  # the source was read again
    assert runner.invoke(app, ["features", "--lake", str(lake), "--no-crops"]).exit_code == 0


@pytest.mark.parametrize("command", ["ingest", "features", "sql", "check"])
def test_a_lake_path_that_is_a_file_or_missing_gives_one_line(tmp_path: Path, command: str) -> None:
    a_file = tmp_path / "lake.txt"
    a_file.write_text("not a lake")
    logs = _logs(tmp_path / "logs", sources=1)
    for lake in (a_file, tmp_path / "missing"):
        if command == "ingest" and lake != a_file:
            continue  # ingest creates a missing lake
        args = {
            "ingest": ["ingest", str(logs), "--lake", str(lake)],
            "features": ["features", "--lake", str(lake)],
            "sql": ["sql", "SELECT 1", "--lake", str(lake)],
            "check": ["lake", "check", "--lake", str(lake)],
        }[command]
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_USAGE, result.output  # a path that is no lake: bad usage
        assert str(lake) in _one_line_error(result.output)


def _stamp_version(path: Path, version: bytes) -> None:
    table = pq.read_table(path)
    pq.write_table(
        table.replace_schema_metadata({**table.schema.metadata, FORMAT_VERSION_KEY: version}), path
    )


@pytest.mark.parametrize("version", [b"99", b"two"])
def test_a_lake_of_another_format_version_gets_advice_that_works(tmp_path: Path, version: bytes) -> None:
    logs, lake = _logs(tmp_path / "logs", sources=1), tmp_path / "lake"
    assert _ingest_cli(logs, lake, tmp_path)[0] == 0
    _stamp_version(manifest_file(lake), version)
    for args in (
        ["ingest", str(logs), "--lake", str(lake), "--force"],
        ["features", "--lake", str(lake)],
        ["sql", "SELECT count(*) FROM picks", "--lake", str(lake)],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_FAILED, result.output
        assert "pickeval ingest LOGS --lake NEW_LAKE" in _one_line_error(result.output)
    code, output = _ingest_cli(logs, tmp_path / "new-lake", tmp_path)  # the advice, followed
    assert code == 0, output
    assert Lake(tmp_path / "new-lake").table("picks").num_rows == 3


def test_a_second_writer_is_refused_with_exit_3(tmp_path: Path) -> None:
    logs, lake = _logs(tmp_path / "logs", sources=1), tmp_path / "lake"
    assert _ingest_cli(logs, lake, tmp_path)[0] == 0
    with lock_held_elsewhere(lake):
        code, output = _ingest_cli(logs, lake, tmp_path, "--force")
        assert code == EXIT_LOCKED
        assert "locked by a test holding the lock" in _one_line_error(output)
        features = runner.invoke(app, ["features", "--lake", str(lake)])
        assert features.exit_code == EXIT_LOCKED, features.output
        with pytest.raises(LakeLockedError):
            compute_features(lake, CONFIG)
    started = time.monotonic()
    assert compute_features(lake, CONFIG).result.features == 3  # the lock went with its holder
    assert time.monotonic() - started < 60
    assert (lake / LOCK_FILE).exists()


def test_features_a_killed_run_wrote_are_never_read(tmp_path: Path) -> None:
    logs, lake = _logs(tmp_path / "logs", sources=1), tmp_path / "lake"
    assert _ingest_cli(logs, lake, tmp_path)[0] == 0
    compute_features(lake, CONFIG)
    # What a killed run's orphaned workers leave: the same rows in another file, which no commit lists.
    (written,) = Lake(lake).files("features")
    shutil.copy(written, written.with_name(f"part-f{FEATURE_SET_VERSION}-0000000000000000.parquet"))
    assert len(list((lake / "features").glob("*/*/*.parquet"))) == 2
    report = compute_features(lake, CONFIG)
    assert report.removed["features"].rows == 0 and report.result.features == 0
    rows = Lake(lake).table("features", schema=FEATURES_SCHEMA)
    assert sorted(rows["pick_id"].to_pylist()) == sorted(set(rows["pick_id"].to_pylist()))
    assert rows.num_rows == 3
