"""Logs in object storage (``s3://bucket/prefix``): found by listing, fetched to local scratch by the
worker that reads them, hashed while they download.

The log readers (`pickeval.logs`) read local files: a rosbag2 directory is several files, MCAP and
SQLite readers seek. So a worker downloads its source (one file, or every object of a bag directory)
into its scratch folder, feeding each chunk to the source's content hash as it arrives (the same hash
as `pickeval.lake.manifest.content_hash` of the local copy: a log has one source id wherever it is
read from), reads the copy with today's readers, and deletes it. The manifest records the object's
``s3://`` address as the source's path.
"""

from __future__ import annotations

import hashlib
import shutil
from typing import TYPE_CHECKING

from pickeval.lake import storage
from pickeval.logs.formats import LOG_SUFFIXES, METADATA_FILE

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["fetch_source", "remove_copy", "search_remote"]

_CHUNK = 1 << 20


def search_remote(path: Path) -> list[Path]:
    """The logs at or under the S3 path ``path``, sorted: a log object itself, each bag directory
    (a prefix holding ``metadata.yaml``) once, and every other object with a log suffix."""
    if storage.is_file(path):
        return [path]
    objects = sorted(storage.list_files(path, recursive=True))
    bags = sorted({p.parent for p in objects if p.name == METADATA_FILE})
    found = list(bags)
    for obj in objects:
        in_bag = any(obj.is_relative_to(bag) for bag in bags)
        if not in_bag and obj.suffix in LOG_SUFFIXES:
            found.append(obj)
    return sorted(found)


def _objects(source: Path) -> list[Path]:
    if storage.is_file(source):
        return [source]
    return sorted(storage.list_files(source, recursive=True))


def fetch_source(paths: tuple[Path, ...], scratch: Path) -> tuple[tuple[Path, ...], str, int]:
    """Download the S3 source ``paths`` into ``scratch``; returns the local copies, and the content
    hash and size of the bytes downloaded."""
    digest = hashlib.sha256()
    size = 0
    local: list[Path] = []
    scratch.mkdir(parents=True, exist_ok=True)
    for i, path in enumerate(paths):
        target = scratch / str(i) / path.name
        objects = _objects(path)
        is_dir = objects != [path]
        for obj in objects:
            copy = target / obj.relative_to(path) if is_dir else target
            if is_dir:  # as `content_hash` does for a directory: each file's relative name first
                digest.update(str(obj.relative_to(path)).encode() + b"\0")
            copy.parent.mkdir(parents=True, exist_ok=True)
            with storage.open_input(obj) as remote, copy.open("wb") as out:
                while chunk := remote.read(_CHUNK):
                    digest.update(chunk)
                    size += len(chunk)
                    out.write(chunk)
        local.append(target)
    return tuple(local), digest.hexdigest(), size


def remove_copy(scratch: Path) -> None:
    shutil.rmtree(scratch, ignore_errors=True)
