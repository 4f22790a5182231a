"""Scene images in the lake: where each scene's blobs are (file and row group), and reading them.

``scene_images`` is written in small row groups (`IMAGE_ROW_GROUP` scenes each), so a reader that
knows a scene's row group reads a few scenes' blobs, never a whole file. `index_images` finds the row
groups from the ``scene_id`` column alone; `iter_blobs` streams encoded blobs as zero-copy Arrow
buffers (the features decode straight from Arrow memory); `SceneImageIndex` decodes scenes on demand.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pickeval.errors import LakeError
from pickeval.lake import storage
from pickeval.lake.parquet import IMAGE_BLOB_COLUMNS, open_file, read_row_groups
from pickeval.schemas.images import decode_image

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence
    from pathlib import Path

    import pyarrow.parquet as pq


@dataclass(frozen=True, order=True)
class ImageLocation:
    path: Path
    row_group: int


@dataclass(frozen=True)
class SceneImages:
    """The decoded images of one scene; None where the scene has no such image."""

    scene_id: str
    rgb: np.ndarray | None
    depth: np.ndarray | None
    instances: np.ndarray | None


def _row_groups(pf: pq.ParquetFile, path: Path) -> Iterator[tuple[int, list[str]]]:
    """``(row group, scene ids)`` of an opened ``scene_images`` file, from one read of the key column."""
    if "scene_id" not in pf.schema_arrow.names:
        msg = f"{path}: table 'scene_images' has no scene_id column; re-ingest its source"
        raise LakeError(msg)
    keys = read_row_groups(pf, path, range(pf.num_row_groups), ["scene_id"])["scene_id"].to_pylist()
    start = 0
    for group in range(pf.num_row_groups):
        end = start + pf.metadata.row_group(group).num_rows
        yield group, keys[start:end]
        start = end


def index_images(files: Iterable[Path]) -> dict[str, ImageLocation]:
    """Where each scene's image row lives; the first file (in order) holding a scene wins."""
    index: dict[str, ImageLocation] = {}
    for path in files:
        for group, ids in _row_groups(open_file(path), path):
            for scene_id in ids:
                index.setdefault(scene_id, ImageLocation(path, group))
    return index


def iter_blobs(
    locations: dict[str, ImageLocation], *, columns: Sequence[str] = IMAGE_BLOB_COLUMNS
) -> Iterator[tuple[str, dict[str, pa.Buffer | None]]]:
    """``(scene_id, blobs)`` of the given scenes, one row group at a time in file order.

    ``blobs`` maps each of ``columns`` to its encoded blob, None when the row or the file has none.
    Only the row groups holding the scenes are read, one at a time: a worker holds a few scenes' blobs
    at once, and memory freed by one row group serves the next.
    """
    by_file: dict[Path, set[int]] = {}
    for loc in locations.values():
        by_file.setdefault(loc.path, set()).add(loc.row_group)
    wanted = set(locations)
    for path in sorted(by_file):
        pf = open_file(path, memory_map=True)
        present = [c for c in columns if c in pf.schema_arrow.names]
        for group in sorted(by_file[path]):
            data = read_row_groups(pf, path, [group], ["scene_id", *present])
            blobs = {c: blob_buffers(data.column(c)) if c in present else None for c in columns}
            for i, scene_id in enumerate(data.column("scene_id").to_pylist()):
                if scene_id in wanted:
                    wanted.discard(scene_id)
                    yield scene_id, {c: b[i] if b is not None else None for c, b in blobs.items()}


def blob_buffers(column: pa.ChunkedArray | pa.Array) -> list[pa.Buffer | None]:
    """The values of a binary column as zero-copy slices of its data buffer (None for nulls).

    Slicing the data buffer by the offsets costs microseconds a row group, where
    ``column[i].as_buffer()`` builds a scalar per value (about 80 us each, a tenth of a scene's decode).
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
            raise LakeError(msg)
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


def _decoded(blob: pa.Buffer | None) -> np.ndarray | None:
    return decode_image(blob) if blob is not None else None


class SceneImageIndex:
    """Decoded images of scenes on demand, for readers that load scenes one at a time (training).

    ``files_of`` maps each scene to the ``scene_images`` file that holds it (from the scenes table,
    one read); a file's row groups are indexed the first time one of its scenes is asked for.
    """

    def __init__(self, files_of: dict[str, Path]) -> None:
        self._file_of = files_of
        self._files: dict[Path, tuple[pq.ParquetFile, dict[str, int]]] = {}

    def __contains__(self, scene_id: object) -> bool:
        return scene_id in self._file_of

    def _open(self, path: Path) -> tuple[pq.ParquetFile, dict[str, int]]:
        if path not in self._files:
            pf = open_file(path)
            group_of = {s: group for group, ids in _row_groups(pf, path) for s in ids}
            self._files[path] = (pf, group_of)
        return self._files[path]

    def location(self, scene_id: str) -> tuple[Path, int] | None:
        """The file and row group holding the images of ``scene_id`` (``None``: not in the lake);
        scenes of one row group cost one read together."""
        path = self._file_of.get(scene_id)
        if path is None or not storage.exists(path):
            return None
        group = self._open(path)[1].get(scene_id)
        return None if group is None else (path, group)

    def load(self, scene_ids: Iterable[str]) -> dict[str, SceneImages]:
        """Decoded images of ``scene_ids``; scenes without images in the lake are absent."""
        by_file: dict[Path, set[str]] = {}
        for scene_id in scene_ids:
            path = self._file_of.get(scene_id)
            if path is not None and storage.exists(path):
                by_file.setdefault(path, set()).add(scene_id)
        out: dict[str, SceneImages] = {}
        for path, ids in by_file.items():
            pf, group_of = self._open(path)
            groups = sorted({group_of[i] for i in ids if i in group_of})
            rows = read_row_groups(pf, path, groups, ["scene_id", *IMAGE_BLOB_COLUMNS])
            blobs = {c: blob_buffers(rows.column(c)) for c in IMAGE_BLOB_COLUMNS}
            for i, scene_id in enumerate(rows.column("scene_id").to_pylist()):
                if scene_id in ids and scene_id not in out:
                    decoded = {c: _decoded(b[i]) for c, b in blobs.items()}
                    out[scene_id] = SceneImages(scene_id, **decoded)
        return out
