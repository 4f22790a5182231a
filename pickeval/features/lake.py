"""Reading the lake tables the features need, and writing the features' own tables atomically.

Layout: ``LAKE/<table>/cell_id=<id>/date=<YYYY-MM-DD>/*.parquet``. Files whose name starts with ``.`` or
``_`` are ignored (as pyarrow and Spark do), so a writer's temporary file is never read half-written.
Where the lake has a manifest (``pickeval ingest`` writes one), only the part files of the sources it
lists as committed are read: other part files are leftovers of an interrupted ingest. Every file read
must carry pickeval's format version. The features write into folders named exactly like the picks
partition they come from.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pickeval.lake.manifest import MANIFEST_FILE, Manifest
from pickeval.lake.parts import source_of
from pickeval.schemas.version import FORMAT_VERSION_KEY, check_format_version

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence
    from pathlib import Path

PICK_COLUMNS: tuple[str, ...] = (
    "pick_id",
    "scene_id",
    "target_instance_id",
    "pixel_u",
    "pixel_v",
    "z",
    "approach_x",
    "approach_y",
    "approach_z",
    "wrist_rotation",
    "cup_mask",
    "score",
    "cup_x",
    "cup_y",
    "cup_radius",
    "source_id",
)
SCENE_COLUMNS: tuple[str, ...] = ("scene_id", "fx", "fy", "cx", "cy", "width", "height")
SEGMENT_COLUMNS: tuple[str, ...] = ("scene_id", "instance_id", "semantic_class", "confidence")
IMAGE_COLUMNS: tuple[str, ...] = ("scene_id", "rgb", "depth", "instances")


class LakeReadError(RuntimeError):
    """A lake file lacks what the features need."""


@dataclass(frozen=True)
class Partition:
    """One ``cell_id=<id>/date=<day>`` folder of a table."""

    cell_dir: str  # folder name as on disk, e.g. "cell_id=cell-a"
    date_dir: str

    @property
    def cell_id(self) -> str:
        return unquote(self.cell_dir.partition("=")[2])

    @property
    def date(self) -> str:
        return unquote(self.date_dir.partition("=")[2])

    def path(self, lake: Path, table: str) -> Path:
        return lake / table / self.cell_dir / self.date_dir


def partitions(lake: Path, table: str) -> list[Partition]:
    """The table's partitions, sorted; empty when the table folder does not exist."""
    root = lake / table
    if not root.is_dir():
        return []
    found = []
    for cell in sorted(root.iterdir()):
        if not (cell.is_dir() and cell.name.startswith("cell_id=")):
            continue
        found += [
            Partition(cell.name, day.name)
            for day in sorted(cell.iterdir())
            if day.is_dir() and day.name.startswith("date=")
        ]
    return found


def committed_sources(lake: Path) -> set[str] | None:
    """Source ids the lake's manifest lists as committed; ``None`` for a lake without a manifest."""
    if not (lake / MANIFEST_FILE).exists():
        return None
    return Manifest.load(lake).committed_ids()


def data_files(folder: Path, *, committed: set[str] | None = None) -> list[Path]:
    """The Parquet files of a partition folder, hidden and temporary files excluded; with
    ``committed``, only the part files of those sources."""
    if not folder.is_dir():
        return []
    found = sorted(
        p for p in folder.iterdir() if p.suffix == ".parquet" and not p.name.startswith((".", "_"))
    )
    if committed is None:
        return found
    return [p for p in found if source_of(p) in committed]


def read_files(files: Sequence[Path], columns: Sequence[str], *, table: str) -> pa.Table:
    """``columns`` of every file, concatenated; names the file and column when one is missing."""
    parts = []
    for path in files:
        schema = pq.read_schema(path)
        check_format_version((schema.metadata or {}).get(FORMAT_VERSION_KEY), where=str(path))
        missing = [c for c in columns if c not in schema.names]
        if missing:
            msg = (
                f"{path}: table {table!r} lacks column(s) {', '.join(missing)} that the features need; "
                "re-ingest the source with a pickeval that writes the current lake schema"
            )
            raise LakeReadError(msg)
        parts.append(pq.read_table(path, columns=list(columns)))
    if not parts:
        return pa.table({c: pa.array([], pa.null()) for c in columns})
    return pa.concat_tables(parts, promote_options="permissive")


def read_partition(
    lake: Path, table: str, part: Partition, columns: Sequence[str], *, committed: set[str] | None
) -> pa.Table:
    """``columns`` of one partition of an ingested table (committed sources only, see the module)."""
    return read_files(data_files(part.path(lake, table), committed=committed), columns, table=table)


@dataclass(frozen=True)
class ImageLocation:
    path: Path
    row_group: int


def index_scene_images(files: Iterable[Path]) -> dict[str, ImageLocation]:
    """Where each scene's image row lives: reads only the ``scene_id`` column of each row group."""
    index: dict[str, ImageLocation] = {}
    for path in files:
        reader = pq.ParquetFile(path)
        meta = reader.schema_arrow.metadata or {}
        check_format_version(meta.get(FORMAT_VERSION_KEY), where=str(path))
        if "scene_id" not in reader.schema_arrow.names:
            msg = f"{path}: table 'scene_images' has no scene_id column; re-ingest the source"
            raise LakeReadError(msg)
        for group in range(reader.num_row_groups):
            ids = reader.read_row_group(group, columns=["scene_id"]).column(0).to_pylist()
            for scene_id in ids:
                index.setdefault(scene_id, ImageLocation(path, group))
    return index


def iter_scene_images(
    locations: dict[str, ImageLocation], *, columns: Sequence[str] = IMAGE_COLUMNS[1:]
) -> Iterator[tuple[str, dict[str, pa.Buffer | None]]]:
    """``(scene_id, blobs)`` of the given scenes, one row group at a time in file order.

    ``blobs`` maps each of ``columns`` (rgb, depth, instances) to its encoded blob, null when the row or
    the file has none. Only the row groups holding the scenes are read, and only one at a time: a
    worker holds a few scenes' blobs at once, and memory freed by one row group serves the next.
    """
    by_file: dict[Path, set[int]] = {}
    for loc in locations.values():
        by_file.setdefault(loc.path, set()).add(loc.row_group)
    wanted = set(locations)
    for path in sorted(by_file):
        reader = pq.ParquetFile(path, memory_map=True)
        present = [c for c in columns if c in reader.schema_arrow.names]
        for group in sorted(by_file[path]):
            data = reader.read_row_group(group, columns=["scene_id", *present], use_threads=False)
            blobs = {c: blob_buffers(data.column(c)) if c in present else None for c in columns}
            for i, scene_id in enumerate(data.column("scene_id").to_pylist()):
                if scene_id in wanted:
                    wanted.discard(scene_id)
                    yield scene_id, {c: b[i] if b is not None else None for c, b in blobs.items()}


def blob_buffers(column: pa.ChunkedArray | pa.Array) -> list[pa.Buffer | None]:
    """The values of a binary column as zero-copy slices of its data buffer (``None`` for nulls).

    Buffers, not bytes: blobs are decoded straight from Arrow memory. Slicing the data buffer by the
    offsets costs microseconds a row group, where ``column[i].as_buffer()`` builds a scalar per value
    (about 80 us each, a tenth of a scene's decode time).
    """
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    out: list[pa.Buffer | None] = []
    for chunk in chunks:
        if pa.types.is_large_binary(chunk.type):
            offset_type: type[np.integer] = np.int64
        elif pa.types.is_binary(chunk.type):
            offset_type = np.int32
        else:
            msg = f"expected a binary column of image blobs, got type {chunk.type}"
            raise LakeReadError(msg)
        validity, offsets_buf, data = chunk.buffers()
        if data is None:  # every value null or empty
            data = pa.py_buffer(b"")
        offsets = np.frombuffer(offsets_buf, offset_type)[chunk.offset : chunk.offset + len(chunk) + 1]
        valid = chunk.is_valid().to_numpy(zero_copy_only=False) if validity is not None else None
        for i in range(len(chunk)):
            if valid is not None and not valid[i]:
                out.append(None)
            else:
                start = int(offsets[i])
                out.append(data.slice(start, int(offsets[i + 1]) - start))
    return out


def write_atomic(
    table: pa.Table,
    path: Path,
    *,
    row_group_size: int | None = None,
    compression: str = "zstd",
    blob_columns: Sequence[str] = (),
) -> None:
    """Write ``table`` to ``path`` through a hidden temporary file and a rename: readers see the whole
    file or none of it. ``blob_columns`` get neither dictionary encoding nor statistics: distinct
    blobs never repeat, and hashing and comparing them only costs write time."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex}.tmp")
    others = [name for name in table.column_names if name not in blob_columns]
    options: dict[str, Any] = {"use_dictionary": others, "write_statistics": others} if blob_columns else {}
    try:
        pq.write_table(table, tmp, row_group_size=row_group_size, compression=compression, **options)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
