"""The lake on disk: writing one source's part files, and reading tables and scene images back.

Layout: ``<lake>/<table>/cell_id=<cell>/date=<YYYY-MM-DD>/part-<source_id>.parquet`` plus
``<lake>/manifest.parquet``. Every source owns exactly one file per table and partition, named by its
content hash, so replacing a source's rows is a file operation and a re-ingest of the same bytes
rewrites the same names. Files are written to ``<lake>/_staging`` and moved into place with
``os.replace``; the manifest, written last, is the commit record (see `pickeval.lake.manifest`).

Plain Parquet: DuckDB reads ``read_parquet('<lake>/picks/**/*.parquet', hive_partitioning = true)``
without pickeval. :func:`read_table` additionally reads only committed sources and checks the format
version of every file.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from pickeval.schemas.images import decode_image
from pickeval.schemas.lake import PARTITION_COLUMNS, TABLES, file_schema
from pickeval.schemas.version import FORMAT_VERSION_KEY, check_format_version

if TYPE_CHECKING:
    from collections.abc import Iterable

    import numpy as np

STAGING = "_staging"
PART_PATTERN = re.compile(r"^part-(?P<source_id>[0-9a-f]+)\.parquet$")

IMAGE_ROW_GROUP = 8
"""Rows per row group of ``scene_images``: reading one scene reads at most 8 scenes' blobs."""
TABLE_ROW_GROUP = 65_536
_BLOB_COLUMNS = ("rgb", "depth", "instances")


def part_name(source_id: str) -> str:
    return f"part-{source_id}.parquet"


def partition_path(table: str, cell_id: str, date: str) -> Path:
    """The folder of one partition, relative to the lake."""
    return Path(table) / f"cell_id={cell_id}" / f"date={date}"


def staged(staging: Path, relative: Path) -> Path:
    """Where the part file ``relative`` (lake-relative) waits in a source's staging folder.

    Flat names: a staging folder holds no partition tree, so removing it after the commit is one
    directory, not dozens (directory removal dominated small commits).
    """
    return staging / "~".join(relative.parts)


def source_of(path: Path) -> str | None:
    """The source id a part file belongs to, from its name; None for other files."""
    match = PART_PATTERN.match(path.name)
    return match["source_id"] if match else None


def part_files(lake: Path, table: str) -> list[Path]:
    """Every part file of ``table`` in the lake, committed or not."""
    root = lake / table
    return (
        sorted(p for p in root.glob("cell_id=*/date=*/part-*.parquet") if source_of(p))
        if root.is_dir()
        else []
    )


def _writer_options(table: str) -> dict[str, Any]:
    if table == "scene_images":
        # Blobs are compressed by their own codec: compressing them again costs time and saves nothing, and
        # min/max statistics of megabyte blobs would bloat the footer.
        return {
            "compression": {"scene_id": "zstd", "codec": "zstd", **dict.fromkeys(_BLOB_COLUMNS, "none")},
            "use_dictionary": ["scene_id", "codec"],
            "write_statistics": ["scene_id", "width", "height"],
        }
    return {"compression": "zstd", "compression_level": 1}


class PartWriter:
    """Writes the rows of one source into ``staging``: one file per table and partition.

    Rows arrive one by one (``add``); they are buffered per file and written as row groups, so a
    source's images are on disk soon after they were read.
    """

    def __init__(self, staging: Path, *, source_id: str, image_row_group: int = IMAGE_ROW_GROUP) -> None:
        self._staging = staging
        self._source_id = source_id
        self._row_group = {name: TABLE_ROW_GROUP for name in TABLES} | {"scene_images": image_row_group}
        self._buffers: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
        self._writers: dict[tuple[str, str, str], pq.ParquetWriter] = {}
        self.files: list[Path] = []  # relative to staging (and to the lake once committed)

    def add(self, table: str, row: dict[str, Any]) -> None:
        key = (table, row["cell_id"], row["date"])
        buffer = self._buffers.setdefault(key, [])
        buffer.append(row)
        if len(buffer) >= self._row_group[table]:
            self._write(key)

    def _write(self, key: tuple[str, str, str]) -> None:
        table = key[0]
        rows = self._buffers.pop(key, [])
        if not rows:
            return
        writer = self._writers.get(key)
        if writer is None:
            relative = partition_path(*key) / part_name(self._source_id)
            self._staging.mkdir(parents=True, exist_ok=True)
            target = staged(self._staging, relative)
            writer = pq.ParquetWriter(target, file_schema(table), **_writer_options(table))
            self._writers[key] = writer
            self.files.append(relative)
        writer.write_table(pa.Table.from_pylist(rows, schema=file_schema(table)))

    def close(self) -> list[Path]:
        """Write what is buffered, close every file and return their lake-relative paths (see `staged`)."""
        for key in list(self._buffers):
            self._write(key)
        for writer in self._writers.values():
            writer.close()
        self._writers.clear()
        return list(self.files)


def write_table_file(path: Path, table: str, rows: pa.Table) -> None:
    """Write ``rows`` of ``table`` to ``path`` atomically (temporary file, then ``os.replace``)."""
    tmp = path.with_name(f".{path.name}.tmp")
    path.parent.mkdir(parents=True, exist_ok=True)
    row_group = IMAGE_ROW_GROUP if table == "scene_images" else TABLE_ROW_GROUP
    pq.write_table(rows, tmp, row_group_size=row_group, **_writer_options(table))
    tmp.replace(path)


def read_file(path: Path) -> pa.Table:
    """One part file, with its format version checked; partition columns are not added."""
    table = pq.read_table(path)
    check_format_version((table.schema.metadata or {}).get(FORMAT_VERSION_KEY), where=str(path))
    return table


def filter_file(path: Path, table: str, keep: pa.Array) -> int:
    """Rewrite the part file ``path`` keeping the rows where ``keep`` is true; return rows removed."""
    rows = read_file(path)
    kept = rows.filter(keep)
    removed = rows.num_rows - kept.num_rows
    if removed:
        if kept.num_rows:
            write_table_file(path, table, kept.replace_schema_metadata(file_schema(table).metadata))
        else:
            path.unlink()
    return removed


def read_table(
    lake: Path | str,
    name: str,
    *,
    columns: list[str] | None = None,
    sources: Iterable[str] | None = None,
) -> pa.Table:
    """Table ``name`` of the lake with its partition columns, from committed sources only.

    ``sources`` restricts the read to these source ids; by default the sources that the manifest lists
    as ingested. Raises `FormatVersionError` for a file of another format version.
    """
    from pickeval.lake.manifest import Manifest

    lake = Path(lake)
    schema = TABLES[name]
    committed = set(sources) if sources is not None else Manifest.load(lake).committed_ids()
    tables = []
    for path in part_files(lake, name):
        if source_of(path) not in committed:
            continue
        pf = pq.ParquetFile(path)
        check_format_version((pf.schema_arrow.metadata or {}).get(FORMAT_VERSION_KEY), where=str(path))
        file_columns = [
            c for c in (pf.schema_arrow.names if columns is None else columns) if c not in PARTITION_COLUMNS
        ]
        part = pf.read(columns=file_columns)
        cell = path.parent.parent.name.removeprefix("cell_id=")
        date = path.parent.name.removeprefix("date=")
        for column, value in (("cell_id", cell), ("date", date)):
            if columns is None or column in columns:
                part = part.append_column(
                    schema.field(column), pa.array([value] * part.num_rows, pa.string())
                )
        tables.append(part)
    wanted = schema.names if columns is None else columns
    target = pa.schema([schema.field(c) for c in wanted])
    if not tables:
        return target.empty_table()
    return pa.concat_tables([t.select(wanted).cast(target) for t in tables])


@dataclass(frozen=True)
class SceneImages:
    """The decoded images of one scene; None where the scene has no such image."""

    scene_id: str
    rgb: np.ndarray | None
    depth: np.ndarray | None
    instances: np.ndarray | None


class SceneImageIndex:
    """Where the images of every scene of a lake are: part file and row group.

    Built once from the scenes table (one read), then each :meth:`load` reads only the row groups that
    hold the scenes asked for. A reader that loads scenes one at a time (training, crops) keeps one.
    """

    def __init__(self, lake: Path | str) -> None:
        self.lake = Path(lake)
        scenes = read_table(self.lake, "scenes", columns=["scene_id", "source_id", "cell_id", "date"])
        self._file_of: dict[str, Path] = {}
        for row in scenes.to_pylist():
            folder = partition_path("scene_images", row["cell_id"], row["date"])
            self._file_of[row["scene_id"]] = self.lake / folder / part_name(row["source_id"])
        self._files: dict[Path, tuple[pq.ParquetFile, dict[str, int]]] = {}

    def __contains__(self, scene_id: object) -> bool:
        return scene_id in self._file_of

    def _open(self, path: Path) -> tuple[pq.ParquetFile, dict[str, int]]:
        if path not in self._files:
            pf = pq.ParquetFile(path)
            check_format_version((pf.schema_arrow.metadata or {}).get(FORMAT_VERSION_KEY), where=str(path))
            keys = pf.read(columns=["scene_id"])["scene_id"].to_pylist()  # one read of the key column
            group_of, start = {}, 0
            for group in range(pf.num_row_groups):
                end = start + pf.metadata.row_group(group).num_rows
                group_of.update(dict.fromkeys(keys[start:end], group))
                start = end
            self._files[path] = (pf, group_of)
        return self._files[path]

    def load(self, scene_ids: Iterable[str]) -> dict[str, SceneImages]:
        """Decoded images of ``scene_ids``; scenes without images in the lake are absent."""
        by_file: dict[Path, set[str]] = {}
        for scene_id in scene_ids:
            path = self._file_of.get(scene_id)
            if path is not None and path.exists():
                by_file.setdefault(path, set()).add(scene_id)
        out: dict[str, SceneImages] = {}
        for path, ids in by_file.items():
            pf, group_of = self._open(path)
            groups = sorted({group_of[i] for i in ids if i in group_of})
            rows = pf.read_row_groups(groups, columns=["scene_id", *_BLOB_COLUMNS])
            for row in rows.filter(
                pc.is_in(rows["scene_id"], pa.array(sorted(ids), pa.string()))
            ).to_pylist():
                blobs = {c: decode_image(row[c]) if row[c] is not None else None for c in _BLOB_COLUMNS}
                out[row["scene_id"]] = SceneImages(row["scene_id"], **blobs)
        return out


def load_scene_images(lake: Path | str, scene_ids: Iterable[str]) -> dict[str, SceneImages]:
    """Decode the images of ``scene_ids`` (see `SceneImageIndex` to load many scenes one by one)."""
    wanted = list(scene_ids)
    return SceneImageIndex(lake).load(wanted) if wanted else {}
