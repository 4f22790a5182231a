from __future__ import annotations

import json
from typing import TYPE_CHECKING

from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.logs.inspect import inspect_log
from tests.support.logs import (
    ATTEMPT,
    IMAGE,
    storage_file,
    truncated_copy,
    write_json_mcap,
    write_ros1_bag,
    write_ros2_bag,
)

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_inspect_json_lists_format_topics_and_agreeing_counts(tmp_path: Path) -> None:
    bag = write_ros2_bag(tmp_path / "bag", zstd=True)
    old = write_ros1_bag(tmp_path / "old.bag")
    result = runner.invoke(app, ["inspect", str(bag.path), str(old.path), "--json"])
    assert result.exit_code == 0, result.output
    reports = {r["path"]: r for r in json.loads(result.stdout)}
    ros2 = reports[str(bag.path)]
    assert ros2["format"] == "ros2-mcap"
    assert ros2["compression"] == "zstd"
    assert ros2["count_source"] == "metadata.yaml"
    assert ros2["counts_agree"] is True
    assert {t["topic"]: (t["type"], t["read_count"], t["expected_count"]) for t in ros2["topics"]} == {
        ATTEMPT: ("pickeval_msgs/msg/PickAttempt", 6, 6),
        IMAGE: ("sensor_msgs/msg/Image", 4, 4),
    }
    assert ros2["duration_s"] > 0
    assert reports[str(old.path)]["format"] == "ros1"
    assert reports[str(old.path)]["messages_read"] == old.total


def test_inspect_exit_1_and_one_stderr_line_per_unreadable_path(tmp_path: Path) -> None:
    good = write_json_mcap(tmp_path / "plain.mcap")
    empty = tmp_path / "empty.bag"
    empty.write_bytes(b"")
    missing = tmp_path / "missing.db3"
    result = runner.invoke(app, ["inspect", str(good.path), str(empty), str(missing), "--json"])
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith(f"error: {empty}: empty file")
    assert lines[1].startswith(f"error: {missing}: no such file")
    assert "Traceback" not in result.output
    assert [r["format"] for r in json.loads(result.stdout)] == ["mcap"]


def test_inspect_usage_error_is_exit_2() -> None:
    assert runner.invoke(app, ["inspect"]).exit_code == 2
    assert runner.invoke(app, ["inspect", "x.bag", "--no-such-option"]).exit_code == 2


def test_inspect_table_shows_disagreement_and_loss(tmp_path: Path) -> None:
    bag = write_ros2_bag(tmp_path / "bag", images=12, width=320, height=240)
    file = storage_file(bag.path)
    truncated_copy(file, file, 0.5)
    result = runner.invoke(app, ["inspect", str(bag.path)], env={"COLUMNS": "200"})
    assert result.exit_code == 0  # readable in part: the losses are reported, not failed on
    assert "NO" in result.stdout
    assert "truncated" in result.stdout
    assert "count_mismatch" in result.stdout


def test_inspect_log_reports_undecodable_topics_as_raw(tmp_path: Path) -> None:
    report = inspect_log(write_json_mcap(tmp_path / "plain.mcap").path)
    raw = {t.topic: t.undecoded_reason for t in report.topics}
    assert raw["/diagnostics/json"] is None
    assert "protobuf" in (raw["/foxglove/scene"] or "")
    assert report.counts_agree is True
    assert report.count_source == "mcap summary"
