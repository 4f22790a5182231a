"""What one source task is given (`SourceTask`), what it gives back (`SourceResult`), and what an
ingest did with all of them (`IngestReport`).

Shared by the task (`pickeval.ingest.pipeline.ingest_source`, run in a worker) and the committer
(`pickeval.ingest.commit`), which turns a result into lake rows.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pickeval.config.plain_text import one_line
from pickeval.lake.manifest import FAILED, HELD, OK, PARTIAL
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.ingest.topic_map import TopicMap

__all__ = [
    "HELD_BACK_EARLIER",
    "INGEST_REPORT_SCHEMA",
    "SKIPPED",
    "IngestReport",
    "SourceResult",
    "SourceTask",
]

SKIPPED = "skipped"
HELD_BACK_EARLIER = (
    "held back earlier: a damaged copy of a path whose complete rows are kept (--force replaces)"
)
"""The message of a source skipped unread because the same bytes were held back by an earlier run."""


@dataclass(frozen=True)
class SourceTask:
    index: int
    paths: tuple[Path, ...]
    name: str  # the source's path as recorded in the manifest
    staging: Path
    topic_map: TopicMap
    codec: str
    known_ids: frozenset[str]  # committed source ids to skip (empty with --force)
    held_ids: frozenset[str] = frozenset()  # damaged copies held back earlier, skipped too
    lake: Path | None = None  # a lake on S3: the worker uploads its part files there (`uploaded`)


@dataclass(frozen=True)
class UploadedFile:
    """A part file that a worker wrote to the lake's store (S3) under a write-once name, not
    committed yet: what the driver's add action needs, so that its commit asks the store nothing."""

    relative: Path  # the part file's lake-relative name as the source's writer made it (`files`)
    path: Path  # where it is in the lake
    size: int
    rows: int
    modified_ms: int


@dataclass(frozen=True)
class SourceResult:
    """What a task did; ``files`` are lake-relative, waiting in ``staging`` (see `lake.staged`)."""

    index: int
    name: str
    status: str  # ok, partial, failed, skipped
    message: str = ""
    source_id: str | None = None
    size: int = 0
    reader: str | None = None
    cell_id: str | None = None
    staging: Path | None = None
    files: tuple[Path, ...] = ()
    scene_ids: tuple[str, ...] = ()
    pick_ids: tuple[str, ...] = ()
    counts: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0
    uploaded: tuple[UploadedFile, ...] = ()  # on S3: ``files`` as the worker uploaded them


INGEST_REPORT_SCHEMA = pa.schema(
    [
        ("source", pa.string()),
        ("status", pa.string()),
        ("message", pa.string()),
        ("source_id", pa.string()),
        ("size", pa.int64()),
        ("reader", pa.string()),
        ("cell_id", pa.string()),
        ("scenes", pa.int64()),
        ("picks", pa.int64()),
        ("seconds", pa.float64()),
    ]
)


@dataclass
class IngestReport(Tabular):
    results: list[SourceResult] = field(default_factory=list)
    skipped_paths: list[str] = field(default_factory=list)  # "<path>: skipped: <reason>": not logs

    def to_arrow(self) -> pa.Table:
        """One row per source: its status, reader, counts of scenes and picks, time; skipped paths too."""
        rows = [
            {
                "source": r.name,
                "status": r.status,
                "message": r.message,
                "source_id": r.source_id,
                "size": r.size,
                "reader": r.reader,
                "cell_id": r.cell_id,
                "scenes": len(r.scene_ids),
                "picks": len(r.pick_ids),
                "seconds": r.seconds,
            }
            for r in self.results
        ]
        for line in self.skipped_paths:
            path, _, reason = line.partition(": skipped: ")
            rows.append({"source": path, "status": "skipped", "message": reason, "scenes": 0, "picks": 0})
        return pa.Table.from_pylist(rows, schema=INGEST_REPORT_SCHEMA)

    def by_status(self, status: str) -> list[SourceResult]:
        return [r for r in self.results if r.status == status]

    @property
    def nothing_read(self) -> bool:
        """True when no source could be read (none ingested, none already in the lake)."""
        return not any(r.status != FAILED for r in self.results)

    @property
    def held(self) -> list[SourceResult]:
        """Sources kept out of the lake as damaged copies: held now, or skipped as held earlier."""
        return [r for r in self.results if r.status == HELD or r.message == HELD_BACK_EARLIER]

    def summary(self) -> str:
        """The totals in one line: sources by what became of them (held ones named, with why), and
        the rows written, or that nothing was."""
        held = self.held
        statuses = Counter(r.status for r in self.results if all(r is not h for h in held))
        ingested = [r for r in self.results if r.status in (OK, PARTIAL)]
        rows: Counter[str] = Counter()
        for result in ingested:
            rows.update(result.counts.get("rows", {}))
        named = "; ".join(f"{one_line(r.name)}: {_why_held(r)}" for r in held)  # a path may hold a newline
        line = (
            f"{len(self.results)} sources: {len(ingested)} ingested ({statuses[PARTIAL]} with losses), "
            f"{statuses[SKIPPED]} already in the lake, {len(held)} held{f' ({named})' if held else ''}, "
            f"{statuses[FAILED]} failed; "
        )
        if not ingested:
            return line + "nothing written to the lake"
        return line + f"{rows['scenes']} scenes, {rows['picks']} picks, {rows['quarantine']} rows quarantined"


def _why_held(result: SourceResult) -> str:
    if result.status != HELD:
        return "held back by an earlier run, unchanged since (--force replaces the lake's rows)"
    now = int(result.counts.get("rows", {}).get("scenes", 0))
    return f"a damaged copy, {now} scenes readable; the lake keeps its earlier rows (--force replaces them)"
