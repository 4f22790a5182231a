from __future__ import annotations

import datetime
import shutil
from typing import TYPE_CHECKING

import duckdb
import numpy as np
import pyarrow.parquet as pq
import pytest

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake, PartWriter
from pickeval.lake.layout import part_files, part_name, staged
from pickeval.schemas.images import AUTO_CODECS, blob_codec, codecs_label, encode_image, scene_codecs
from pickeval.schemas.lake import file_schema, scene_key
from pickeval.schemas.version import FORMAT_VERSION, FORMAT_VERSION_KEY, FormatVersionError
from tests.support.cell_logs import any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

    # The ingested lake and the arrays logged per capture stamp.
    LoggedLake = tuple[Path, dict[int, dict[str, np.ndarray]]]

COLUMNS = ("rgb", "depth", "instances")


def _image_row(i: int) -> dict[str, object]:
    blob = encode_image(np.full((4, 5), i, np.uint16))
    return {"scene_id": f"{i:016x}", "codec": "zstd1", "width": 5, "height": 4, "rgb": None,
            "depth": blob, "instances": blob, "cell_id": "c", "date": "2026-01-01"}  # fmt: skip


def test_scene_images_are_written_in_small_row_groups_with_the_format_version(tmp_path: Path) -> None:
    writer = PartWriter(tmp_path, source_id="ab12")
    for i in range(20):
        writer.add("scene_images", _image_row(i))
    (relative,) = writer.close()
    assert str(relative) == "scene_images/cell_id=c/date=2026-01-01/part-ab12.parquet"
    path = staged(tmp_path, relative)
    assert path.parent == tmp_path  # staged flat, moved into its partition at commit
    meta = pq.ParquetFile(path).metadata
    assert [meta.row_group(i).num_rows for i in range(meta.num_row_groups)] == [8, 8, 4]
    assert meta.metadata[FORMAT_VERSION_KEY] == str(FORMAT_VERSION).encode()
    names = [meta.row_group(0).column(j).path_in_schema for j in range(meta.num_columns)]
    depth = meta.row_group(0).column(names.index("depth"))
    assert depth.compression == "UNCOMPRESSED"  # blobs are compressed already
    assert not depth.is_stats_set  # no megabyte min/max in the footer
    assert pq.read_schema(path).names == file_schema("scene_images").names  # no partition columns


@pytest.fixture(scope="module")
def lake(tmp_path_factory: pytest.TempPathFactory) -> LoggedLake:
    root = tmp_path_factory.mktemp("lake")
    log = write_cell_log(root / "logs" / "cell-a" / "bag", scenes=20, width=612, height=512)
    ingest([root / "logs"], root / "lake", options=IngestOptions(topic_map=any_size_map()))
    return root / "lake", log.images


def test_scene_images_load_the_logged_arrays(lake: LoggedLake) -> None:
    path, images = lake
    stamp = sorted(images)[13]
    scene_id = scene_key("cell-t", stamp)
    loaded = Lake(path).scene_images().load([scene_id])
    scene = loaded[scene_id]
    assert np.array_equal(scene.rgb, images[stamp]["color"])  # type: ignore[arg-type]
    assert np.array_equal(scene.depth, images[stamp]["depth"])  # type: ignore[arg-type]
    assert np.array_equal(scene.instances, images[stamp]["instances"])  # type: ignore[arg-type]
    assert Lake(path).scene_images().load(["0" * 16]) == {}


def test_read_table_adds_partition_columns_and_skips_uncommitted_files(lake: LoggedLake) -> None:
    path, images = lake
    scenes = Lake(path).table("scenes")
    assert scenes.num_rows == len(images)
    assert set(scenes["cell_id"].to_pylist()) == {"cell-t"}
    assert set(scenes["date"].to_pylist()) == {"2026-01-01"}
    assert Lake(path).table("picks", columns=["pick_id", "label"]).column_names == ["pick_id", "label"]
    (committed,) = part_files(path, "scenes")
    stray = committed.with_name(part_name("ab" * 32))
    shutil.copy(committed, stray)  # a file no commit lists: never read
    try:
        assert Lake(path).table("scenes").num_rows == len(images)
    finally:
        stray.unlink()


def test_duckdb_reads_the_lake_without_pickeval(lake: LoggedLake) -> None:
    path, images = lake
    relation = duckdb.sql(
        f"SELECT cell_id, date, count(*) AS n, sum(CASE WHEN label THEN 1 ELSE 0 END) AS ok "
        f"FROM read_parquet('{path}/picks/**/*.parquet', hive_partitioning = true) GROUP BY ALL"
    )
    assert relation is not None  # a SELECT always yields a relation
    rows = relation.fetchall()
    # attempt i has outcome code i % 7; 0 is success. DuckDB types the date partition itself.
    expected = (
        "cell-t",
        datetime.date(2026, 1, 1),
        len(images),
        sum(1 for i in range(len(images)) if i % 7 == 0),
    )
    assert rows == [expected]


def test_a_file_of_another_format_version_is_refused(lake: LoggedLake, tmp_path: Path) -> None:
    path, _ = lake
    (picks,) = part_files(path, "picks")
    table = pq.read_table(picks)
    meta = {**table.schema.metadata, FORMAT_VERSION_KEY: b"99"}
    pq.write_table(table.replace_schema_metadata(meta), tmp_path / "x.parquet")
    original = picks.read_bytes()
    try:
        picks.write_bytes((tmp_path / "x.parquet").read_bytes())
        with pytest.raises(FormatVersionError, match="format_version 99"):
            Lake(path).table("picks")
    finally:
        picks.write_bytes(original)


def test_a_scene_image_index_loads_scenes_one_by_one(lake: LoggedLake) -> None:
    path, images = lake
    index = Lake(path).scene_images()
    assert "0" * 16 not in index
    for stamp in sorted(images)[::7]:
        scene_id = scene_key("cell-t", stamp)
        assert scene_id in index
        (scene,) = index.load([scene_id]).values()
        assert np.array_equal(scene.depth, images[stamp]["depth"])  # type: ignore[arg-type]
    assert len(index.load([scene_key("cell-t", s) for s in images])) == len(images)


def _blob_codecs(lake: Path) -> tuple[set[str], dict[str, set[str]]]:
    images = Lake(lake).table("scene_images")
    columns = {c: {blob_codec(b) for b in images[c].to_pylist() if b is not None} for c in COLUMNS}
    return set(images["codec"].to_pylist()), columns


def test_scene_images_get_a_codec_per_column(lake: LoggedLake) -> None:
    path, _ = lake
    labels, columns = _blob_codecs(path)
    assert columns == {c: {AUTO_CODECS[c]} for c in COLUMNS}
    assert columns["depth"] == {"lz4"} and columns["rgb"] == {"zstd1"}
    assert labels == {"rgb=zstd1,depth=lz4,instances=zstd1"}


@pytest.mark.parametrize("codec", ["lz4", "png", "depth=zstd1"])
def test_every_codec_setting_ingests_losslessly(tmp_path: Path, codec: str) -> None:
    log = write_cell_log(tmp_path / "logs" / "bag", scenes=3)
    options = IngestOptions(topic_map=any_size_map(), codec=codec)
    ingest([tmp_path / "logs"], tmp_path / "lake", options=options)
    labels, columns = _blob_codecs(tmp_path / "lake")
    assert columns == {c: {name} for c, name in scene_codecs(codec).items()}
    assert labels == {codecs_label(scene_codecs(codec))}
    loaded = Lake(tmp_path / "lake").scene_images().load([scene_key("cell-t", s) for s in log.scene_stamps])
    assert len(loaded) == 3
    for stamp in log.scene_stamps:
        scene, truth = loaded[scene_key("cell-t", stamp)], log.images[stamp]
        assert np.array_equal(scene.rgb, truth["color"])  # type: ignore[arg-type]
        assert np.array_equal(scene.depth, truth["depth"])  # type: ignore[arg-type]
        assert np.array_equal(scene.instances, truth["instances"])  # type: ignore[arg-type]


def test_an_unknown_codec_setting_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown image codec 'jpeg'"):
        IngestOptions(codec="jpeg")
    with pytest.raises(ValueError, match="names column 'colour'"):
        IngestOptions(codec="colour=lz4")
