from __future__ import annotations

import json
from datetime import UTC, datetime
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.logs.export import export_log, parse_time, topic_file_name
from pickeval.schemas.version import FORMAT_VERSION, FORMAT_VERSION_KEY
from tests.support.logs import (
    ATTEMPT,
    IMAGE,
    JSON_TOPIC,
    PERIOD_NS,
    START_NS,
    image_bytes,
    write_json_mcap,
    write_ros1_bag,
    write_ros2_bag,
)

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


@pytest.mark.parametrize("kind", ["ros2", "ros1"])
def test_export_builds_typed_tables_from_the_definitions(tmp_path: Path, kind: str) -> None:
    log = write_ros2_bag(tmp_path / "bag") if kind == "ros2" else write_ros1_bag(tmp_path / "cell.bag")
    result = export_log(log.path, [ATTEMPT, IMAGE], tmp_path / "out")
    assert {t.topic: t.rows for t in result.tables} == log.counts
    attempts = pq.read_table(tmp_path / "out" / "picking__attempt.parquet")
    schema = attempts.schema
    assert schema.field("log_time").type == pa.timestamp("ns", tz="UTC")
    assert schema.field("attempt_id").type == pa.uint64()
    assert schema.field("cup_x").type == pa.list_(pa.float32())
    candidate = schema.field("candidate").type
    assert pa.types.is_struct(candidate)
    assert candidate.field("point").type == pa.struct(
        [pa.field("x", pa.float64()), pa.field("y", pa.float64()), pa.field("z", pa.float64())]
    )
    assert candidate.field("cup_mask").type == pa.uint32()
    rows = attempts.to_pylist()
    assert [r["attempt_id"] for r in rows] == log.payloads[ATTEMPT]
    assert rows[0]["candidate"]["cup_mask"] == 0b101
    assert rows[0]["cup_x"] == pytest.approx([0.0, 0.02])
    assert attempts.column("log_time").cast(pa.int64()).to_pylist() == log.times[ATTEMPT]
    images = pq.read_table(tmp_path / "out" / "camera__color__image_raw.parquet")
    assert images.schema.field("data").type == pa.binary()  # uint8[] stays bytes
    assert images.column("data")[2].as_py() == image_bytes(2, 32, 24)
    meta = images.schema.metadata
    assert meta[FORMAT_VERSION_KEY] == str(FORMAT_VERSION).encode()
    assert meta[b"pickeval.source"] == str(log.path).encode()
    assert meta[b"pickeval.msgtype"] == b"sensor_msgs/msg/Image"
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]  # temp files renamed


def test_empty_topic_still_gets_its_full_schema(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", images=0)
    (table,) = [t for t in export_log(log.path, [IMAGE], tmp_path / "out").tables]
    assert table.rows == 0
    schema = pq.read_schema(table.path)
    assert schema.field("data").type == pa.binary()
    assert pa.types.is_struct(schema.field("header").type)


def test_time_window_and_missing_topic(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", attempts=10, images=0)
    result = export_log(
        log.path,
        [ATTEMPT, "/not/there"],
        tmp_path / "out",
        start_ns=START_NS + 3 * PERIOD_NS,
        end_ns=START_NS + 7 * PERIOD_NS,
    )
    assert result.missing_topics == ["/not/there"]
    table = pq.read_table(result.tables[0].path)
    assert table.column("attempt_id").to_pylist() == [3, 4, 5, 6]


def test_json_topic_exports_the_json_text(tmp_path: Path) -> None:
    log = write_json_mcap(tmp_path / "plain.mcap")
    (table,) = export_log(log.path, [JSON_TOPIC], tmp_path / "out").tables
    values = pq.read_table(table.path).column("json").to_pylist()
    assert [json.loads(v) for v in values] == log.payloads[JSON_TOPIC]


def test_cli_export_with_iso_window(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", attempts=10, images=2)
    start = datetime.fromtimestamp((START_NS + 2 * PERIOD_NS) / 1e9, tz=UTC).isoformat()
    args = ["export", str(log.path), "--topics", ATTEMPT, "--topics", IMAGE, "--out", str(tmp_path / "o")]
    result = runner.invoke(app, [*args, "--start", start])
    assert result.exit_code == 0, result.output
    assert pq.read_metadata(tmp_path / "o" / "picking__attempt.parquet").num_rows == 8
    assert pq.read_metadata(tmp_path / "o" / "camera__color__image_raw.parquet").num_rows == 0
    assert runner.invoke(app, [*args, "--start", "yesterday"]).exit_code == 2
    missing = runner.invoke(app, ["export", str(log.path), "--topics", "/nope", "--out", str(tmp_path / "p")])
    assert missing.exit_code == 1
    assert "/nope is not in the log" in missing.stderr


def test_cli_export_of_several_logs_writes_one_folder_each(tmp_path: Path) -> None:
    first = write_ros2_bag(tmp_path / "a" / "bag")
    second = write_ros2_bag(tmp_path / "b" / "bag", storage="sqlite3")
    result = runner.invoke(
        app, ["export", str(tmp_path), "--topics", ATTEMPT, "--out", str(tmp_path / "out")]
    )
    assert result.exit_code == 0, result.output
    tables = sorted((tmp_path / "out").rglob("*.parquet"))
    assert [t.parent.name for t in tables] == ["bag", "bag_2"]
    assert [pq.read_metadata(t).num_rows for t in tables] == [first.counts[ATTEMPT], second.counts[ATTEMPT]]


def test_parse_time_and_file_names() -> None:
    assert parse_time("1970-01-01T00:00:01.5") == 1_500_000_000
    assert parse_time("1970-01-01T01:00:00+01:00") == 0
    assert topic_file_name("/camera/color/image_raw") == "camera__color__image_raw.parquet"
    assert topic_file_name("/a b") == "a_b.parquet"
