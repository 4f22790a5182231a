"""Threat: SQL from an analyst (or pasted from elsewhere) that writes, reads outside the lake, or sees
rows an interrupted ingest left behind (items 6 and 8 of the review).

Guarantees: ``pickeval sql`` and ``pickeval.sql.connect_sql`` are read-only. Every statement that would
touch a file (``COPY ... TO``, ``COPY ... (PARTITION_BY, OVERWRITE)``, ``read_csv('/etc/passwd')``,
``ATTACH``, ``INSTALL``, ``SET enable_external_access``) is refused and the lake's bytes stay as they
were. The views show committed rows only: a part file moved into place before its manifest was
written is invisible. Results go to disk through ``--out`` only, outside the lake. Each on local
disk and on S3 (`tests.support.lake_root`; on S3 the hostile statements name ``s3://`` objects).
"""

from __future__ import annotations

from contextlib import chdir
from typing import TYPE_CHECKING

import duckdb
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval import sql
from pickeval.cli import app
from pickeval.errors import EXIT_USAGE, ConfigError
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, storage
from pickeval.lake.layout import part_name, source_of
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

    from tests.support.lake_root import LakeRoot

runner = CliRunner()


@pytest.fixture
def lake(lake_root: LakeRoot, tmp_path: Path) -> Path:
    write_cell_log(tmp_path / "logs" / "cell" / "bag", scenes=4, start_ns=START_NS + 5)
    ingest([tmp_path / "logs"], lake_root.lake, options=IngestOptions(topic_map=any_size_map()))
    return lake_root.lake


def _hostile(lake: Path, tmp_path: Path) -> list[str]:
    (picks,) = (storage.uri(p) for p in Lake(lake).files("picks"))
    return [
        f"COPY (SELECT 1 AS x) TO '{picks}' (FORMAT parquet)",
        f"COPY (SELECT * FROM picks) TO '{storage.uri(lake / 'scene_images')}' "
        "(FORMAT parquet, PARTITION_BY (cell_id), OVERWRITE)",
        "SELECT * FROM read_csv('/etc/passwd')",
        f"SELECT * FROM read_parquet('{picks}')",
        f"ATTACH '{tmp_path / 'other.db'}' AS other",
        f"COPY (SELECT 1) TO '{tmp_path / 'anywhere.csv'}'",
        "INSTALL httpfs",
        "SET enable_external_access = true",
        "SET allowed_directories = ['/']",
    ]


def test_every_statement_that_touches_a_file_is_refused(
    lake: Path, lake_root: LakeRoot, tmp_path: Path
) -> None:
    before = lake_root.contents()
    con = sql.connect_sql(lake)
    for statement in _hostile(lake, tmp_path):
        with pytest.raises(duckdb.Error):
            con.execute(statement)
    assert lake_root.contents() == before
    assert not (tmp_path / "anywhere.csv").exists() and not (tmp_path / "other.db").exists()
    assert con.execute("SELECT count(*) FROM picks").fetchall() == [(4,)]  # still usable


def test_the_command_refuses_them_with_one_line_and_exit_2(
    lake: Path, lake_root: LakeRoot, tmp_path: Path
) -> None:
    before = lake_root.contents()
    for statement in _hostile(lake, tmp_path):
        result = runner.invoke(app, ["sql", statement, "--lake", lake_root.arg])
        assert result.exit_code == EXIT_USAGE, statement
        assert result.output.startswith("error: ") and result.output.count("\n") == 1, result.output
    assert lake_root.contents() == before


def test_results_are_exported_outside_the_lake_only(lake: Path, lake_root: LakeRoot, tmp_path: Path) -> None:
    out = tmp_path / "export" / "picks.parquet"
    result = runner.invoke(
        app, ["sql", "SELECT pick_id, label FROM picks", "--lake", lake_root.arg, "--out", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert pq.read_table(out).num_rows == 4
    csv = tmp_path / "picks.csv"
    assert sql.export_query(lake, "SELECT pick_id FROM picks", csv) == 4
    assert csv.read_text().count("\n") == 5
    refusal = "local disk only" if lake_root.remote else "inside the lake"  # an S3 lake: both
    with pytest.raises(ConfigError, match=refusal):
        sql.export_query(lake, "SELECT 1", lake / "picks" / "x.parquet")
    # an object store is no place for --out (a local folder named `s3:` would get the file)
    remote = "s3://somewhere/picks.parquet"
    with chdir(tmp_path):
        result = runner.invoke(app, ["sql", "SELECT 1", "--lake", lake_root.arg, "--out", remote])
    assert result.exit_code == EXIT_USAGE and result.output.count("\n") == 1, result.output
    assert "local disk only" in result.output and not (tmp_path / "s3:").exists()


def test_views_show_committed_files_only(lake: Path, lake_root: LakeRoot) -> None:
    # A kill between moving a source's files into place and its commit leaves this:
    for table in ("scenes", "picks"):
        (committed,) = Lake(lake).files(table)
        assert source_of(committed) is not None
        lake_root.copy(committed, committed.with_name(part_name("f" * 64)))
    con = sql.connect_sql(lake)
    assert con.execute("SELECT count(*) FROM picks").fetchall() == [(4,)]
    assert con.execute("SELECT count(*) FROM scenes").fetchall() == [(4,)]
    assert not any("f" * 64 in statement for statement in sql.view_statements(lake))
