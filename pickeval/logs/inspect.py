"""What a log holds and whether it reads completely (``pickeval inspect``).

For each log: format, storage files, compression, time range, topics with types and counts, and
whether the counts read agree with the file's own metadata/summary/index. Counting reads every message
(undecoded, so it is fast); ``decode=True`` also deserialises each one, which finds payloads that do
not fit their type.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from pickeval.logs.reader import LogReadError, ReadLoss, UnreadableLogError, find_logs, open_log, search_logs

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path


@dataclass(frozen=True)
class TopicReport:
    topic: str
    msgtype: str
    encoding: str
    expected: int | None  # from the log's metadata/summary/index
    read: int
    undecoded_reason: str | None

    @property
    def agrees(self) -> bool | None:
        """None when the log lists no count for the topic."""
        return None if self.expected is None else self.expected == self.read


@dataclass
class LogReport:
    path: Path
    format: str
    storage_files: list[Path]
    compression: str | None
    start_ns: int | None
    end_ns: int | None
    count_source: str | None
    topics: list[TopicReport]
    losses: list[ReadLoss] = field(default_factory=list)

    @property
    def messages_read(self) -> int:
        return sum(t.read for t in self.topics)

    @property
    def duration_s(self) -> float | None:
        if self.start_ns is None or self.end_ns is None:
            return None
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def counts_agree(self) -> bool | None:
        """True when every listed count matches, False when one does not, None when none are listed."""
        verdicts = [t.agrees for t in self.topics if t.agrees is not None]
        return all(verdicts) if verdicts else None


def inspect_log(path: Path, *, decode: bool = False) -> LogReport:
    """Read ``path`` completely and report on it; raises :class:`LogReadError` if it cannot be read."""
    with open_log(path) as source:
        for _ in source.messages(decode=decode):
            pass
        read = source.read_counts()
        topics = [
            TopicReport(
                t.topic, t.msgtype, t.encoding, t.expected_count, read.get(t.topic, 0), t.undecoded_reason
            )
            for t in source.topics.values()
        ]
        return LogReport(
            path=source.path,
            format=source.format,
            storage_files=list(source.storage_files),
            compression=source.compression,
            start_ns=source.start_ns,
            end_ns=source.end_ns,
            count_source=source.count_source,
            topics=topics,
            losses=list(source.losses),
        )


def inspect_logs(
    paths: Iterable[Path], *, decode: bool = False
) -> tuple[list[LogReport], list[LogReadError]]:
    """Reports of every log found under ``paths`` and the errors of those that cannot be read."""
    reports: list[LogReport] = []
    errors: list[LogReadError] = []
    paths = list(paths)
    for path in paths:
        if path.is_dir() and not find_logs([path]):
            errors.append(
                UnreadableLogError(path, "no .bag, .db3 or .mcap logs and no rosbag2 directory under it")
            )
    search = search_logs(paths)
    errors += [UnreadableLogError(path, f"skipped: {reason}") for path, reason in search.skipped]
    for log in search.logs:
        try:
            reports.append(inspect_log(log, decode=decode))
        except LogReadError as err:
            errors.append(err)
    return reports, errors


def _iso(ns: int | None) -> str | None:
    if ns is None:
        return None
    return datetime.fromtimestamp(ns / 1e9, tz=UTC).isoformat()


def report_to_json(report: LogReport) -> dict[str, Any]:
    return {
        "path": str(report.path),
        "format": report.format,
        "storage_files": [str(p) for p in report.storage_files],
        "compression": report.compression,
        "start": _iso(report.start_ns),
        "end": _iso(report.end_ns),
        "start_ns": report.start_ns,
        "end_ns": report.end_ns,
        "duration_s": report.duration_s,
        "count_source": report.count_source,
        "messages_read": report.messages_read,
        "counts_agree": report.counts_agree,
        "topics": [
            {
                "topic": t.topic,
                "type": t.msgtype,
                "encoding": t.encoding,
                "expected_count": t.expected,
                "read_count": t.read,
                "agrees": t.agrees,
                "decoded": t.undecoded_reason is None,
                "undecoded_reason": t.undecoded_reason,
            }
            for t in report.topics
        ],
        "losses": [
            {
                "kind": loss.kind,
                "reason": loss.reason,
                "offset": loss.offset,
                "messages_lost": loss.messages_lost,
                "topic": loss.topic,
                "file": str(loss.file) if loss.file else None,
            }
            for loss in report.losses
        ],
    }
