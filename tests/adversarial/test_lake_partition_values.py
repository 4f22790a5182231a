"""Threat: cell ids from a log become folder names (items 1-2 of the review).

Guarantee: a partition value never leaves its folder. Values are percent-encoded the hive way
(``/warehouse/cell_1`` -> ``cell_id=%2Fwarehouse%2Fcell_1``), and pickeval, DuckDB and pyarrow all
read back the original id; a rerun skips the source. Values no folder name can hold (control
characters, more than 128 characters) fail their source with one line naming the field and the fix.
On local disk and on S3 alike: object keys hold the same encoded names, nothing is written outside
the lake's prefix, and polars finds every file of the Delta log under its own name.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import duckdb
import pyarrow.dataset as ds
import pytest

from pickeval import sql
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, storage
from pickeval.lake.delta import LOG_FOLDER
from pickeval.lake.layout import decode_value, encode_value
from pickeval.lake.snapshot import MANIFEST_TABLE
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

    from tests.support.lake_root import LakeRoot

OPTIONS = IngestOptions(topic_map=any_size_map())
# Sub-second stamps, as real clocks give them.
STAMP = START_NS + 123_456_789


def _ingest(root: LakeRoot, cell_id: str) -> list[str]:
    logs = root.scratch / "logs"
    write_cell_log(logs / "cell" / "bag", scenes=3, cell_id=cell_id, start_ns=STAMP)
    report = ingest([logs], root.lake, options=OPTIONS)
    return [r.status for r in report.results]


def _outside_files(root: LakeRoot) -> list[Path]:
    """Files that ingest wrote outside the lake (the logs excepted): in the test's folder, and on
    S3 in the test's bucket."""
    logs = root.scratch / "logs"
    return [p for p in root.bucket_files() if not p.is_relative_to(root.lake) and not p.is_relative_to(logs)]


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
def test_every_reader_sees_the_original_id_and_nothing_leaves_the_lake(
    lake_root: LakeRoot, cell_id: str
) -> None:
    lake = lake_root.lake
    assert _ingest(lake_root, cell_id) == ["ok"]
    assert _outside_files(lake_root) == []
    # every partition folder sits exactly two levels below its table folder
    for path in lake_root.files():
        if path.suffix == ".parquet" and path.parent.name not in (MANIFEST_TABLE, LOG_FOLDER):
            assert path.parent.parent.parent.parent == lake, path  # not the manifest, no Delta checkpoint
    store = Lake(lake)
    assert set(store.table("scenes")["cell_id"].to_pylist()) == {cell_id}
    assert store.table("picks").num_rows == 3
    con = sql.connect_sql(lake)
    assert con.execute("SELECT DISTINCT cell_id FROM picks").fetchall() == [(cell_id,)]
    # readers without pickeval decode the same folder names: pyarrow's hive partitioning, and the
    # Delta log's partition values as polars reads them (each file found under its encoded name)
    fs, where = storage.location(lake / "picks")
    dataset = ds.dataset(where, filesystem=fs, format="parquet", partitioning="hive")
    assert set(dataset.to_table(columns=["cell_id"])["cell_id"].to_pylist()) == {cell_id}
    assert set(lake_root.outside_column("picks", "cell_id")) == {cell_id}
    assert lake_root.outside_rows("picks") == 3
    if not lake_root.remote:  # DuckDB's own reader needs its httpfs extension for S3 (a download)
        glob = str(lake / "picks" / "*" / "*" / "*.parquet")
        rows = duckdb.sql(f"SELECT DISTINCT cell_id FROM read_parquet('{glob}', hive_partitioning = true)")
        assert rows is not None  # a SELECT always yields a relation
        assert rows.fetchall() == [(cell_id,)]
    # a rerun finds the source in the lake
    again = ingest([lake_root.scratch / "logs"], lake, options=OPTIONS)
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
    lake_root: LakeRoot, cell_id: str, reason: str
) -> None:
    logs, lake = lake_root.scratch / "logs", lake_root.lake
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
