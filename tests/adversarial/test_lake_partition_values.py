"""Threat: cell ids from a log become folder names (items 1-2 of the review).

Guarantee: a partition value never leaves its folder. Values are percent-encoded the hive way
(``/warehouse/cell_1`` -> ``cell_id=%2Fwarehouse%2Fcell_1``), and pickeval, DuckDB and pyarrow all
read back the original id; a rerun skips the source. Values no folder name can hold (control
characters, more than 128 characters) fail their source with one line naming the field and the fix.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import duckdb
import pyarrow.dataset as ds
import pytest

from pickeval import sql
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.delta import LOG_FOLDER
from pickeval.lake.layout import decode_value, encode_value
from pickeval.lake.snapshot import MANIFEST_TABLE
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

OPTIONS = IngestOptions(topic_map=any_size_map())
# Sub-second stamps, as real clocks give them.
STAMP = START_NS + 123_456_789


def _ingest(tmp_path: Path, cell_id: str) -> tuple[Path, list[str]]:
    logs, lake = tmp_path / "logs", tmp_path / "deep" / "lake"
    write_cell_log(logs / "cell" / "bag", scenes=3, cell_id=cell_id, start_ns=STAMP)
    report = ingest([logs], lake, options=OPTIONS)
    return lake, [r.status for r in report.results]


def _outside_files(tmp_path: Path, lake: Path) -> list[Path]:
    """Files that ingest wrote outside the lake folder (the logs excepted)."""
    return [
        p
        for p in tmp_path.rglob("*")
        if p.is_file() and not p.is_relative_to(lake) and not p.is_relative_to(tmp_path / "logs")
    ]


@pytest.mark.parametrize(
    "cell_id",
    [
        "x/../../../../escape",
        "/warehouse/cell_1",
        "site/cell",
        "a=b",
        "100%",
        "..",
        ".hidden",
        "cell with spaces and ünïcode",
        "c" * 128,
    ],
)
def test_every_reader_sees_the_original_id_and_nothing_leaves_the_lake(tmp_path: Path, cell_id: str) -> None:
    lake, statuses = _ingest(tmp_path, cell_id)
    assert statuses == ["ok"]
    assert _outside_files(tmp_path, lake) == []
    # every partition folder sits exactly two levels below its table folder
    for path in lake.rglob("*.parquet"):
        if path.parent.name not in (MANIFEST_TABLE, LOG_FOLDER):  # the manifest, Delta checkpoints
            assert path.parent.parent.parent.parent == lake, path
    store = Lake(lake)
    assert set(store.table("scenes")["cell_id"].to_pylist()) == {cell_id}
    assert store.table("picks").num_rows == 3
    con = sql.connect_sql(lake)
    assert con.execute("SELECT DISTINCT cell_id FROM picks").fetchall() == [(cell_id,)]
    # readers without pickeval decode the same folder names
    dataset = ds.dataset(lake / "picks", format="parquet", partitioning="hive")
    assert set(dataset.to_table(columns=["cell_id"])["cell_id"].to_pylist()) == {cell_id}
    glob = str(lake / "picks" / "*" / "*" / "*.parquet")
    rows = duckdb.sql(f"SELECT DISTINCT cell_id FROM read_parquet('{glob}', hive_partitioning = true)")
    assert rows is not None  # a SELECT always yields a relation
    assert rows.fetchall() == [(cell_id,)]
    # a rerun finds the source in the lake
    again = ingest([tmp_path / "logs"], lake, options=OPTIONS)
    assert [r.status for r in again.results] == ["skipped"]


@pytest.mark.parametrize(
    ("cell_id", "reason"),
    [
        ("cell\nid", "control characters"),
        ("cell\x00id", "control characters"),
        ("c" * 300, "at most 128"),
    ],
)
def test_an_id_no_folder_can_hold_fails_its_source_with_one_line(
    tmp_path: Path, cell_id: str, reason: str
) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    write_cell_log(logs / "bad" / "bag", scenes=2, cell_id=cell_id, start_ns=STAMP)
    write_cell_log(logs / "good" / "bag", scenes=2, cell_id="good", start_ns=STAMP + 10**12)
    report = ingest([logs], lake, options=OPTIONS)
    by_name = {r.name.split("/")[-2]: r for r in report.results}
    assert by_name["bad"].status == "failed"
    assert reason in by_name["bad"].message and "cell_id" in by_name["bad"].message
    assert "\n" not in by_name["bad"].message.replace(repr(cell_id)[1:-1], "")
    assert by_name["good"].status == "ok"  # the other sources go on
    assert set(Lake(lake).table("picks")["cell_id"].to_pylist()) == {"good"}


def test_the_encoding_is_reversible_and_folder_safe() -> None:
    for value in ("/warehouse/cell_1", "a=b%c", "..", "ü/.", "x" * 128):
        encoded = encode_value(value)
        assert "/" not in encoded and "=" not in encoded and not encoded.startswith(".")
        assert decode_value(encoded) == value
