"""Parquet files of the lake: how each table is laid out, the one atomic writer, and checked reads.

Every file is written to a hidden temporary name and moved into place by `commit_rename` (fsync, rename,
fsync of the folder), so a reader sees a whole file or none, after a kill or a power cut alike. Every
read goes through `open_file`, which checks the format version and turns a damaged file into a
`DamagedFileError` naming the file and the repair command.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.parquet as pq

from pickeval.errors import LakeError
from pickeval.lake import storage
from pickeval.lake.durable import commit_rename, make_folder
from pickeval.lake.layout import STAGING, Partition, part_name, staged
from pickeval.schemas.lake import TABLES, file_schema
from pickeval.schemas.version import FORMAT_VERSION_KEY, check_format_version

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

IMAGE_ROW_GROUP = 8
"""Rows per row group of ``scene_images``: reading one scene reads at most 8 scenes' blobs."""
TABLE_ROW_GROUP = 65_536
IMAGE_BLOB_COLUMNS = ("rgb", "depth", "instances")

# What a damaged or foreign file raises from pyarrow when its footer or pages are read.
_READ_ERRORS = (pa.ArrowInvalid, pa.ArrowIOError, OSError, ValueError, IndexError)


class DamagedFileError(LakeError):
    """A lake file cannot be read (truncated, overwritten, not Parquet)."""


@dataclass(frozen=True)
class WriteLayout:
    """How a table's files are written, so that a rewritten file looks like a fresh one.

    Blob columns (encoded images) get neither dictionary encoding nor statistics: distinct blobs never
    repeat, and hashing and comparing megabyte values only costs write time and bloats the footer.
    ``blob_compression`` None compresses them like the other columns; ``"none"`` stores blobs that
    their own codec already compressed as they are.
    """

    row_group_size: int | None = None
    compression: str = "zstd"
    compression_level: int | None = None
    blob_columns: tuple[str, ...] = ()
    blob_compression: str | None = None

    def options(self, columns: Sequence[str]) -> dict[str, Any]:
        others = [c for c in columns if c not in self.blob_columns]
        options: dict[str, Any] = {"compression": self.compression}
        if self.compression_level is not None:
            options["compression_level"] = self.compression_level
        if self.blob_columns:
            options["use_dictionary"] = others
            options["write_statistics"] = others
            if self.blob_compression is not None:
                options["compression"] = {
                    **dict.fromkeys(others, self.compression),
                    **dict.fromkeys(self.blob_columns, self.blob_compression),
                }
                options.pop("compression_level", None)
        return options


def table_layout(table: str) -> WriteLayout:
    """The layout of an ingested table's part files."""
    if table == "scene_images":
        return WriteLayout(IMAGE_ROW_GROUP, blob_columns=IMAGE_BLOB_COLUMNS, blob_compression="none")
    return WriteLayout(TABLE_ROW_GROUP, compression_level=1)


class LakeWriteError(LakeError):
    """A lake file cannot be written (disk full, permissions); nothing half-written is left."""


def write_atomic(rows: pa.Table, path: Path, layout: WriteLayout) -> None:
    """Write ``rows`` to ``path`` through a hidden temporary file and a durable rename
    (`commit_rename`); `LakeWriteError` when it cannot be written. On S3, which has no rename, the
    object is uploaded straight to ``path``: nobody sees it before the upload completed."""
    if storage.is_remote(path):
        _upload(rows, path, layout)
        return
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    try:
        make_folder(path.parent)
        pq.write_table(rows, tmp, row_group_size=layout.row_group_size, **layout.options(rows.column_names))
        commit_rename(tmp, path)
    except OSError as err:
        msg = (
            f"{path}: cannot be written ({err.strerror or err}); the lake keeps its last committed "
            "state: free space (or fix permissions) and run again"
        )
        raise LakeWriteError(msg) from err
    finally:
        tmp.unlink(missing_ok=True)


def _upload(rows: pa.Table, path: Path, layout: WriteLayout) -> None:
    try:
        with storage.open_output(path) as sink:
            pq.write_table(
                rows, sink, row_group_size=layout.row_group_size, **layout.options(rows.column_names)
            )
    except OSError as err:
        msg = (
            f"{storage.uri(path)}: cannot be written ({err}); the lake keeps its last committed state: "
            "check the bucket's permissions and run again"
        )
        raise LakeWriteError(msg) from err


def rewrite_staged(rows: pa.Table, path: Path, table: str) -> None:
    """Write ``rows`` over the staged (not yet committed) part file ``path`` of ``table``, in the
    table's layout: the one rewrite the lake allows, since no snapshot lists a staged file."""
    if STAGING not in path.parts:
        msg = f"{path}: not a staged file; committed files are never rewritten (add a new one instead)"
        raise LakeError(msg)
    write_atomic(rows, path, table_layout(table))


def _damaged(path: Path, err: BaseException) -> DamagedFileError:
    return DamagedFileError(
        f"{path}: cannot be read as a lake file ({err}); run `pickeval lake check --lake LAKE` to list "
        "damaged files and `pickeval lake repair --lake LAKE` to set them aside and re-ingest their sources"
    )


def open_file(path: Path, *, memory_map: bool = False) -> pq.ParquetFile:
    """A lake file opened for reading, its format version checked (`FormatVersionError`)."""
    try:
        if storage.is_remote(path):
            pf = pq.ParquetFile(storage.open_input(path))
        else:
            pf = pq.ParquetFile(path, memory_map=memory_map)
    except _READ_ERRORS as err:
        raise _damaged(path, err) from err
    check_format_version((pf.schema_arrow.metadata or {}).get(FORMAT_VERSION_KEY), where=str(path))
    return pf


def read_file(path: Path, columns: Sequence[str] | None = None) -> pa.Table:
    """``columns`` (default all) of one file, format version checked; partition columns not added."""
    pf = open_file(path)
    try:
        return pf.read(columns=list(columns) if columns is not None else None)
    except _READ_ERRORS as err:
        raise _damaged(path, err) from err


def read_row_groups(
    pf: pq.ParquetFile, path: Path, groups: Sequence[int], columns: Sequence[str]
) -> pa.Table:
    """Row groups of the opened file ``pf`` (at ``path``); a damaged page names the file."""
    try:
        return pf.read_row_groups(list(groups), columns=list(columns), use_threads=False)
    except _READ_ERRORS as err:
        raise _damaged(path, err) from err


class PartWriter:
    """Writes the rows of one source into ``staging``: one file per table and partition.

    Rows arrive one by one (``add``); they are buffered per file and written as row groups, so a
    source's images are on disk soon after they were read.
    """

    def __init__(self, staging: Path, *, source_id: str, image_row_group: int = IMAGE_ROW_GROUP) -> None:
        self._staging = staging
        self._source_id = source_id
        self._part_name = part_name(source_id)
        self._layouts = {name: table_layout(name) for name in TABLES}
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
        schema = file_schema(table)
        if writer is None:
            relative = Partition(key[1], key[2]).folder(table) / self._part_name
            self._staging.mkdir(parents=True, exist_ok=True)
            target = staged(self._staging, relative)
            writer = pq.ParquetWriter(target, schema, **self._layouts[table].options(schema.names))
            self._writers[key] = writer
            self.files.append(relative)
        writer.write_table(pa.Table.from_pylist(rows, schema=schema))

    def close(self) -> list[Path]:
        """Write what is buffered, close every file and return their lake-relative paths (see `staged`)."""
        for key in list(self._buffers):
            self._write(key)
        for writer in self._writers.values():
            writer.close()
        self._writers.clear()
        return list(self.files)
