"""What one source task is given (`SourceTask`) and what it gives back (`SourceResult`).

Shared by the task (`pickeval.ingest.pipeline.ingest_source`, run in a worker) and the committer
(`pickeval.ingest.commit`), which turns a result into lake rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.ingest.topic_map import TopicMap

__all__ = ["SKIPPED", "SourceResult", "SourceTask"]

SKIPPED = "skipped"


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
