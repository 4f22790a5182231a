"""Threats: a damaged part file, a lake path that is no lake, a lake of another format version, two
writers at once (items 7, 15, 18 and 19 of the review).

Guarantees:
- a damaged lake file stops ingest and features with one line naming the file and the repair;
  ``pickeval lake check`` lists it, ``pickeval lake repair`` sets it aside and re-ingests its source;
- a lake path that is a file, or missing, or a lake of another format version gives one line with
  advice that works (followed here);
- one writer at a time: a second ``ingest`` or ``features`` exits 3 (on S3: while another machine's
  run holds the pending note); features files a killed run's workers wrote after it died are never
  read (only the driver commits).

Each on local disk and on S3 (`tests.support.lake_root`).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_LOCKED, EXIT_USAGE, LakeLockedError
from pickeval.features import FeatureConfig, compute_features
from pickeval.features.registry import FEATURE_SET_VERSION, FEATURES_SCHEMA
from pickeval.lake import Lake, storage
from pickeval.lake.delta import LOG_FOLDER
from pickeval.lake.layout import DAMAGED, LOCK_FILE
from pickeval.lake.snapshot import manifest_file
from pickeval.lake.transaction import PENDING_FILE
from pickeval.schemas.version import FORMAT_VERSION_KEY
from tests.support.cell_logs import START_NS, write_any_size_map, write_cell_log
from tests.support.lake_root import HOLDER

if TYPE_CHECKING:
    from pathlib import Path

    from tests.support.lake_root import LakeRoot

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
        storage.uri(lake),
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


def _damaged_picks(root: LakeRoot) -> Path:
    """A lake of two sources whose first committed picks file is then truncated (no footer)."""
    code, output = _ingest_cli(_logs(root.scratch / "logs"), root.lake, root.scratch)
    assert code == 0, output
    picks = Lake(root.lake).files("picks")[0]
    root.write_bytes(picks, root.read_bytes(picks)[:100])
    return picks


def test_a_damaged_part_file_stops_ingest_and_features_naming_it(lake_root: LakeRoot) -> None:
    lake, tmp_path = lake_root.lake, lake_root.scratch
    picks = _damaged_picks(lake_root)
    write_cell_log(tmp_path / "more" / "cell-9" / "bag", scenes=2, start_ns=START_NS + 9 * 10**12)
    code, output = _ingest_cli(tmp_path / "more" / "cell-9", lake, tmp_path)
    line = _one_line_error(output)
    assert code == EXIT_FAILED and picks.name in line and "pickeval lake repair" in line
    features = runner.invoke(app, ["features", "--lake", lake_root.arg, "--no-crops"])
    assert features.exit_code == EXIT_FAILED and picks.name in _one_line_error(features.output)
    assert lake_root.outside_rows("scenes") == 6  # the failed runs committed nothing


def test_a_damaged_part_file_is_listed_and_repaired(lake_root: LakeRoot) -> None:
    lake = lake_root.lake
    picks = _damaged_picks(lake_root)
    check = runner.invoke(app, ["lake", "check", "--lake", lake_root.arg])
    assert check.exit_code == EXIT_FAILED
    assert f"damaged: {picks.relative_to(lake)}" in check.output

    repair = runner.invoke(app, ["lake", "repair", "--lake", lake_root.arg])
    assert repair.exit_code == 0, repair.output
    assert storage.is_file(lake / DAMAGED / picks.relative_to(lake))  # set aside, not deleted
    assert runner.invoke(app, ["lake", "check", "--lake", lake_root.arg]).exit_code == 0
    assert Lake(lake).table("picks").num_rows == 6  # the source was read again
    assert runner.invoke(app, ["features", "--lake", lake_root.arg, "--no-crops"]).exit_code == 0


@pytest.mark.parametrize("command", ["ingest", "features", "sql", "check"])
def test_a_lake_path_that_is_a_file_or_missing_gives_one_line(lake_root: LakeRoot, command: str) -> None:
    a_file = lake_root.at("lake.txt")
    lake_root.write_bytes(a_file, b"not a lake")
    logs = _logs(lake_root.scratch / "logs", sources=1)
    for lake in (a_file, lake_root.at("missing")):
        if command == "ingest" and lake != a_file:
            continue  # ingest creates a missing lake
        shown = storage.uri(lake)
        args = {
            "ingest": ["ingest", str(logs), "--lake", shown],
            "features": ["features", "--lake", shown],
            "sql": ["sql", "SELECT 1", "--lake", shown],
            "check": ["lake", "check", "--lake", shown],
        }[command]
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_USAGE, result.output  # a path that is no lake: bad usage
        assert shown in _one_line_error(result.output)
    assert lake_root.files(lake_root.lake.parent) == [a_file]  # nothing written beside it


def _stamp_version(path: Path, version: bytes) -> None:
    with storage.open_input(path) as handle:
        table = pq.read_table(handle)
    with storage.open_output(path) as sink:  # in place (on disk, as a careless hand would)
        pq.write_table(
            table.replace_schema_metadata({**table.schema.metadata, FORMAT_VERSION_KEY: version}), sink
        )


@pytest.mark.parametrize("version", [b"99", b"two"])
def test_a_lake_of_another_format_version_gets_advice_that_works(lake_root: LakeRoot, version: bytes) -> None:
    lake, tmp_path = lake_root.lake, lake_root.scratch
    logs = _logs(tmp_path / "logs", sources=1)
    assert _ingest_cli(logs, lake, tmp_path)[0] == 0
    _stamp_version(manifest_file(lake), version)
    for args in (
        ["ingest", str(logs), "--lake", lake_root.arg, "--force"],
        ["features", "--lake", lake_root.arg],
        ["sql", "SELECT count(*) FROM picks", "--lake", lake_root.arg],
    ):
        result = runner.invoke(app, args)
        assert result.exit_code == EXIT_FAILED, result.output
        assert "pickeval ingest LOGS --lake NEW_LAKE" in _one_line_error(result.output)
    code, output = _ingest_cli(logs, lake_root.at("new-lake"), tmp_path)  # the advice, followed
    assert code == 0, output
    assert Lake(lake_root.at("new-lake")).table("picks").num_rows == 3


def test_a_second_writer_is_refused_with_exit_3(lake_root: LakeRoot, monkeypatch: pytest.MonkeyPatch) -> None:
    lake, tmp_path = lake_root.lake, lake_root.scratch
    logs = _logs(tmp_path / "logs", sources=1)
    assert _ingest_cli(logs, lake, tmp_path)[0] == 0
    version = Lake(lake).version
    with lake_root.held_elsewhere(monkeypatch):
        code, output = _ingest_cli(logs, lake, tmp_path, "--force")
        assert code == EXIT_LOCKED
        assert HOLDER in _one_line_error(output)
        features = runner.invoke(app, ["features", "--lake", lake_root.arg])
        assert features.exit_code == EXIT_LOCKED, features.output
        with pytest.raises(LakeLockedError):
            compute_features(lake, CONFIG)
    assert Lake(lake).version == version  # nothing committed meanwhile
    started = time.monotonic()
    assert compute_features(lake, CONFIG).result.features == 3  # the lock went with its holder
    assert time.monotonic() - started < 60
    if not lake_root.remote:  # on S3 the pending note is the lock, and it is gone
        assert (lake / LOCK_FILE).exists()
    assert not storage.exists(lake / PENDING_FILE)


def test_features_a_killed_run_wrote_are_never_read(lake_root: LakeRoot) -> None:
    lake, tmp_path = lake_root.lake, lake_root.scratch
    logs = _logs(tmp_path / "logs", sources=1)
    assert _ingest_cli(logs, lake, tmp_path)[0] == 0
    compute_features(lake, CONFIG)
    # What a killed run's orphaned workers leave: the same rows in another file, which no commit lists.
    (written,) = Lake(lake).files("features")
    lake_root.copy(written, written.with_name(f"part-f{FEATURE_SET_VERSION}-0000000000000000.parquet"))
    assert len([p for p in lake_root.files(lake / "features") if p.parent.name != LOG_FOLDER]) == 2
    report = compute_features(lake, CONFIG)
    assert report.removed["features"].rows == 0 and report.result.features == 0
    rows = Lake(lake).table("features", schema=FEATURES_SCHEMA)
    assert sorted(rows["pick_id"].to_pylist()) == sorted(set(rows["pick_id"].to_pylist()))
    assert rows.num_rows == 3
    assert lake_root.outside_rows("features") == 3
