"""The manifest: one row per ingested source, keyed by the sha256 of its bytes.

It is the lake's record of its sources, committed last in every transaction
(`pickeval.lake.transaction`), as one file of the manifest's Delta table: a source is ingested exactly
when the snapshot's manifest says so, and its files are exactly the ones the snapshot's tables list.

Statuses (`SourceStatus`): ``ok``; ``partial`` (read with losses, e.g. a truncated file; what was read
is in the lake and the losses are in quarantine); ``failed`` (nothing could be read; no rows);
``superseded`` (the same path now holds other bytes, whose rows replaced these); ``held`` (a damaged
read of a path whose complete earlier version stays in the lake: fewer rows never replace more without
``--force``); ``damaged`` (its part files were found unreadable and set aside by ``pickeval lake
repair``; the next ingest of its path reads it again).
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pickeval.errors import LakeError

if TYPE_CHECKING:
    from collections.abc import Sequence

    import pyarrow as pa


class SourceStatus(StrEnum):
    OK = "ok"
    PARTIAL = "partial"
    FAILED = "failed"
    SUPERSEDED = "superseded"
    HELD = "held"
    DAMAGED = "damaged"


OK, PARTIAL, FAILED, SUPERSEDED, HELD, DAMAGED = (
    SourceStatus.OK,
    SourceStatus.PARTIAL,
    SourceStatus.FAILED,
    SourceStatus.SUPERSEDED,
    SourceStatus.HELD,
    SourceStatus.DAMAGED,
)
COMMITTED = (OK, PARTIAL)
_CHUNK = 1 << 20


def source_files(path: Path) -> list[Path]:
    """The files whose bytes make up a source: the file itself, or every regular file of a bag
    directory (symlinked folders are not followed, so a link loop cannot make the walk endless)."""
    if path.is_dir():
        found = []
        for folder, _, names in os.walk(path, followlinks=False):
            found += [Path(folder) / n for n in names if stat.S_ISREG((Path(folder) / n).stat().st_mode)]
        return sorted(found)
    if not stat.S_ISREG(path.stat().st_mode):  # a FIFO or device would block or never end
        msg = f"{path}: not a regular file"
        raise OSError(msg)
    return [path]


def content_hash(paths: Sequence[Path]) -> tuple[str, int]:
    """``(sha256 hex, total bytes)`` over the files of ``paths`` in order.

    For a directory the relative name of each file is hashed with its bytes, so renaming a file inside
    a bag changes the source id but moving the whole bag elsewhere does not.
    """
    digest = hashlib.sha256()
    size = 0
    for path in paths:
        for file in source_files(path):
            if path.is_dir():
                digest.update(str(file.relative_to(path)).encode() + b"\0")
            with file.open("rb") as handle:
                while chunk := handle.read(_CHUNK):
                    digest.update(chunk)
                    size += len(chunk)
    return digest.hexdigest(), size


@dataclass(frozen=True)
class ManifestEntry:
    """One ingested (or failed) source."""

    source_id: str
    path: str
    size: int
    reader: str | None
    status: str
    counts: dict[str, Any] = field(default_factory=dict)
    message: str = ""
    ingested_at: datetime = field(default_factory=lambda: datetime.now(UTC))
    pickeval_version: str = ""

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "status", SourceStatus(self.status))
        except ValueError as err:
            allowed = ", ".join(s.value for s in SourceStatus)
            msg = f"manifest status must be one of {allowed}, got {self.status!r}"
            raise LakeError(msg) from err

    def row(self) -> dict[str, Any]:
        return {
            "source_id": self.source_id,
            "path": self.path,
            "size": self.size,
            "reader": self.reader,
            "status": str(self.status),
            "counts": json.dumps(self.counts, sort_keys=True),
            "message": self.message,
            "ingested_at": self.ingested_at,
            "pickeval_version": self.pickeval_version,
        }


class Manifest:
    """The manifest of one lake; load, change, then :meth:`save`."""

    def __init__(self, entries: Sequence[ManifestEntry] = ()) -> None:
        self.entries: list[ManifestEntry] = list(entries)

    @classmethod
    def from_table(cls, table: pa.Table) -> Manifest:
        """The manifest from the rows of its file."""
        entries = []
        for row in table.to_pylist():
            row["counts"] = json.loads(row["counts"] or "{}")
            entries.append(ManifestEntry(**row))
        return cls(entries)

    @classmethod
    def load(cls, lake: Path) -> Manifest:
        """The manifest of the lake's latest snapshot."""
        from pickeval.lake.snapshot import read_snapshot  # the snapshot reads manifests: no cycle at import

        return read_snapshot(Path(lake)).manifest

    def save(self, lake: Path, *, app_id: str = "pickeval manifest") -> None:
        """Commit these entries as the lake's manifest (a transaction that changes no table). The caller
        holds the lake's lock."""
        from pickeval.lake.transaction import transaction  # commits import manifests: no cycle at import

        with transaction(Path(lake), app_id=app_id) as tx:
            tx.manifest.entries = list(self.entries)

    def committed_ids(self) -> set[str]:
        """Source ids whose rows are in the lake."""
        return {e.source_id for e in self.entries if e.status in COMMITTED}

    def committed(self, source_id: str) -> ManifestEntry | None:
        return next((e for e in self.entries if e.source_id == source_id and e.status in COMMITTED), None)

    def committed_at(self, path: str) -> list[ManifestEntry]:
        """Committed entries recorded under ``path`` (more than one only for identical copies)."""
        return [e for e in self.entries if e.path == path and e.status in COMMITTED]

    def record(self, entry: ManifestEntry) -> None:
        """Add ``entry``, replacing an earlier row of the same source (a re-ingest or a retried failure)."""
        self.entries = [
            e for e in self.entries if not (e.source_id == entry.source_id and e.status != SUPERSEDED)
        ]
        self.entries.append(entry)

    def supersede(self, source_id: str, *, by: str) -> None:
        self.entries = [
            replace(e, status=SUPERSEDED, message=f"replaced by source {by}")
            if e.source_id == source_id and e.status in COMMITTED
            else e
            for e in self.entries
        ]
