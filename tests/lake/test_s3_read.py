"""A lake on S3 reads as it does on disk: ``Lake("s3://bucket/prefix")``, its snapshots, SQL, polars.

The lake is ingested on local disk and uploaded as it is (its Delta logs hold relative paths), to a
bucket of moto's S3 server on loopback (`tests.support.s3`); every read then goes through the S3 API.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.fs as pafs
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, NotALakeError, storage
from pickeval.sql.connect import connect_sql
from tests.support.cell_logs import START_NS, any_size_map, write_cell_log
from tests.support.s3 import MOTO_MISSING, S3Env, moto_available, upload_tree

pytestmark = pytest.mark.skipif(not moto_available(), reason=MOTO_MISSING)

CELL = "/warehouse/cell 1"  # a partition value that percent-encoding changes: '/' and ' '


@pytest.fixture(scope="module")
def local_lake(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("s3-read")
    write_cell_log(root / "logs" / "bag-0", scenes=4, cell_id=CELL)
    write_cell_log(root / "logs" / "bag-1", scenes=3, start_ns=START_NS + 10**14)
    ingest([root / "logs"], root / "lake", options=IngestOptions(topic_map=any_size_map()))
    return root / "lake"


@pytest.fixture
def s3_lake(local_lake: Path, s3_env: S3Env) -> str:
    uri = s3_env.uri("lakes", "one")
    upload_tree(local_lake, uri)
    return uri


def test_a_lake_uploaded_to_s3_reads_the_rows_of_the_local_one(local_lake: Path, s3_lake: str) -> None:
    local, remote = Lake(local_lake), Lake.open(s3_lake)
    assert repr(remote) == f"Lake({s3_lake!r})"
    assert remote.version == local.version == 1
    for table in ("scenes", "picks", "candidates", "segments"):
        assert remote.table(table).equals(local.table(table)), table
    assert CELL in remote.table("picks", columns=["cell_id"])["cell_id"].to_pylist()
    assert remote.partitions("picks") == local.partitions("picks")
    assert remote.scan("picks").collect().equals(local.scan("picks").collect())
    assert all(storage.is_remote(p) for p in remote.files("picks"))


def test_scene_images_decode_from_s3(local_lake: Path, s3_lake: str) -> None:
    local, remote = Lake(local_lake).scene_images(), Lake.open(s3_lake).scene_images()
    scene = Lake(local_lake).table("scenes", columns=["scene_id"])["scene_id"][0].as_py()
    a, b = local.load([scene])[scene], remote.load([scene])[scene]
    for column in ("rgb", "depth", "instances"):
        assert np.array_equal(getattr(a, column), getattr(b, column)), column


def test_time_travel_on_s3(local_lake: Path, s3_lake: str) -> None:
    first = Lake(s3_lake, as_of=0)
    assert first.version == 0
    assert first.table("picks").equals(Lake(local_lake, as_of=0).table("picks"))
    assert first.table("picks").num_rows < Lake(s3_lake).table("picks").num_rows


def test_sql_on_an_s3_lake(local_lake: Path, s3_lake: str) -> None:
    query = "SELECT count(*) AS n, count(DISTINCT cell_id) AS cells FROM picks"
    expected = connect_sql(local_lake).sql(query).fetchall()
    assert connect_sql(s3_lake).sql(query).fetchall() == expected
    result = CliRunner().invoke(app, ["sql", "--lake", s3_lake, query, "--format", "json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout) == [{"n": expected[0][0], "cells": expected[0][1]}]


def test_polars_reads_the_s3_tables_without_pickeval(local_lake: Path, s3_lake: str) -> None:
    options = storage.delta_options(Path(s3_lake))
    rows = pl.scan_delta(f"{s3_lake}/picks", storage_options=options).select(pl.len()).collect().item()
    assert rows == Lake(local_lake).table("picks").num_rows


def test_a_prefix_without_a_lake_is_refused_in_one_line(s3_env: S3Env) -> None:
    with pytest.raises(NotALakeError, match=r"^--lake s3://\S+/nothing: no lake under this prefix") as err:
        Lake.open(s3_env.uri("nothing"), origin="--lake")
    assert "\n" not in str(err.value)
    result = CliRunner().invoke(app, ["sql", "--lake", s3_env.uri("nothing"), "SELECT 1"])
    assert result.exit_code == 2, result.output


def test_the_environment_points_every_client_at_loopback_only(s3_env: S3Env) -> None:
    filesystem, _ = storage.location(Path(s3_env.uri("x")))
    assert isinstance(filesystem, pafs.S3FileSystem)
    options = storage.delta_options(Path(s3_env.uri("x")))
    assert options is not None and options["AWS_ENDPOINT_URL"].startswith("http://127.0.0.1:")


def test_housekeeping_on_s3_vacuums_lists_the_history_and_checks(s3_lake: str) -> None:
    vacuum = CliRunner().invoke(app, ["lake", "vacuum", "--lake", s3_lake, "--retain", "0"])
    assert vacuum.exit_code == 0, vacuum.output
    # the first manifest's file, which the second commit removed, is the one file no snapshot needs
    assert "would delete: manifest/manifest-00000000-" in vacuum.output
    assert "1 files to delete (dry run" in vacuum.output
    history = CliRunner().invoke(app, ["lake", "history", "--lake", s3_lake])
    assert history.exit_code == 0 and "pickeval ingest" in history.output
    check = CliRunner().invoke(app, ["lake", "check", "--lake", s3_lake, "--deep"])
    assert check.exit_code == 0, check.output
    assert check.output.strip().endswith("files checked, 0 damaged")
