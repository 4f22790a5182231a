"""An opened log: its topics and their counts, its losses, and its messages decoded in log-time order.

:class:`LogSource` merges the storage parts of one log (see :mod:`pickeval.logs.raw`) and decodes
their payloads with one `TypeResolver` per serialisation. :mod:`pickeval.logs.reader` opens logs.
"""

from __future__ import annotations

import heapq
import json
import shutil
from collections import Counter
from dataclasses import dataclass
from operator import attrgetter
from typing import TYPE_CHECKING, Any

from pickeval.errors import LogReadError
from pickeval.logs.msgtypes import shared_resolver
from pickeval.logs.raw import CODEC_CDR, CODEC_JSON, CODEC_ROS1, Definition, LossKind, ReadLoss, StoragePart
from pickeval.schemas.formats import LogFormat

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path
    from types import TracebackType

    from rosbags.typesys.store import Typestore

    from pickeval.logs.bagdir import BagMetadata
    from pickeval.logs.msgtypes import TypeResolver


class UnreadableLogError(LogReadError):
    """A log that cannot be read at all; ``str(err)`` is ``"<path>: <reason>"``."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason


@dataclass(frozen=True, slots=True)
class LogMessage:
    topic: str
    msgtype: str  # normalised ROS 2 style name, e.g. "sensor_msgs/msg/Image"
    log_time_ns: int
    message: Any  # rosbags dataclass for ROS data; dict for json; bytes when it cannot be decoded
    offset: int | None  # byte offset of the message's chunk or record in its file, if known


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    msgtype: str
    expected_count: int | None  # from the file's metadata/summary/index; None if it has none
    encoding: str = "cdr"  # the file's message encoding: cdr, ros1, json, protobuf, ...
    undecoded_reason: str | None = None  # set when messages are handed on as raw bytes, and why


class LogSource:
    """An opened log. Use as a context manager; see :func:`open_log`."""

    def __init__(
        self,
        path: Path,
        fmt: str,
        parts: list[StoragePart],
        *,
        storage_files: list[Path],
        losses: list[ReadLoss],
        metadata: BagMetadata | None = None,
        workdir: Path | None = None,
    ) -> None:
        self.path = path
        self.format = fmt
        self.storage_files = storage_files
        self.losses = losses
        self._parts = parts
        self._workdir = workdir
        self._read: dict[str, int] | None = None
        for part in parts:
            self._extend_losses(part.losses)
        names = {p.compression for p in parts if p.compression}
        if metadata is not None and metadata.compression_mode:
            names.add(f"{metadata.compression_format or 'zstd'} ({metadata.compression_mode})")
        self.compression: str | None = ",".join(sorted(names)) or None
        starts = [p.start_ns for p in parts if p.start_ns is not None]
        ends = [p.end_ns for p in parts if p.end_ns is not None]
        self.start_ns: int | None = min(starts) if starts else (metadata.start_ns if metadata else None)
        self.end_ns: int | None = max(ends) if ends else (metadata.end_ns if metadata else None)
        self._resolvers: dict[str, TypeResolver] = {}
        self.count_source = self._count_source(metadata)
        self.topics: dict[str, TopicInfo] = self._topics(metadata)

    def _count_source(self, metadata: BagMetadata | None) -> str | None:
        if metadata is not None:
            return "metadata.yaml"
        if self.format == LogFormat.ROS1:
            return "bag index"
        if all(c.expected_count is not None for p in self._parts for c in p.channels):
            return "sqlite3 messages table" if self.format == LogFormat.ROS2_SQLITE3 else "mcap summary"
        return None

    def _topics(self, metadata: BagMetadata | None) -> dict[str, TopicInfo]:
        types: dict[str, str] = {}
        encodings: dict[str, str] = {}
        self._codecs: dict[str, str] = {}
        counts: dict[str, int | None] = {}
        reasons: dict[str, str] = {}
        definitions: dict[str, list[tuple[str, Definition]]] = {CODEC_ROS1: [], CODEC_CDR: []}
        for part in self._parts:
            for channel in part.channels:
                types.setdefault(channel.topic, channel.msgtype)
                encodings.setdefault(channel.topic, channel.encoding)
                self._codecs.setdefault(channel.topic, channel.codec)
                previous = counts.get(channel.topic, 0)
                counts[channel.topic] = (
                    None
                    if previous is None or channel.expected_count is None
                    else previous + channel.expected_count
                )
                if channel.codec in definitions:
                    definitions[channel.codec].append((channel.msgtype, channel.definition))
                elif channel.codec != CODEC_JSON:
                    reasons.setdefault(channel.topic, f"no decoder for message encoding {channel.encoding!r}")
        # Logs of one cell embed the same definitions: they share a resolver, whose typestore then
        # parses each definition and compiles each deserialiser once per process, not once per log.
        self._resolvers = {
            codec: shared_resolver(1 if codec == CODEC_ROS1 else 2, tuple(defs))
            for codec, defs in definitions.items()
        }
        for part in self._parts:
            for channel in part.channels:
                resolver = self._resolvers.get(channel.codec)
                if resolver is not None and (reason := resolver.resolve(channel.msgtype)):
                    reasons.setdefault(channel.topic, reason)
        if metadata is not None:
            for topic, (msgtype, count) in metadata.topics.items():
                stored = counts.get(topic)
                if stored is not None and stored != count:
                    self._extend_losses(
                        [
                            ReadLoss(
                                LossKind.METADATA,
                                f"metadata.yaml counts {count} messages on {topic}, the storage files' "
                                f"own summaries {stored}",
                                topic=topic,
                            )
                        ]
                    )
                types.setdefault(topic, msgtype)
                encodings.setdefault(topic, "cdr")
                counts[topic] = count
        return {
            topic: TopicInfo(topic, types[topic], counts.get(topic), encodings[topic], reasons.get(topic))
            for topic in sorted(types)
        }

    def typestore_for(self, topic: str) -> Typestore | None:
        """The typestore holding ``topic``'s type definition; None when its messages are not ROS data."""
        info = self.topics[topic]
        codec = self._codecs.get(topic, CODEC_CDR)  # topics only in metadata.yaml are ROS 2 data
        if info.undecoded_reason or codec not in self._resolvers:
            return None
        return self._resolvers[codec].store

    def _extend_losses(self, new: list[ReadLoss]) -> None:
        for loss in new:
            if loss not in self.losses:
                self.losses.append(loss)

    def messages(
        self,
        topics: Collection[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        decode: bool = True,
    ) -> Iterator[LogMessage]:
        """Messages in log-time order, ``start_ns <= log time < end_ns``; all topics if ``topics`` is None.

        With ``decode=False`` the payloads stay bytes (counting, copying). A full iteration (no filters)
        compares the counts read with the file's own and records each difference in :attr:`losses`.
        """
        wanted = set(topics) if topics is not None else None
        full = wanted is None and start_ns is None and end_ns is None
        counts: Counter[str] = Counter()
        found: list[ReadLoss] = []
        streams = [part.raw_messages(wanted, start_ns, end_ns, found) for part in self._parts]
        try:
            for raw in heapq.merge(*streams, key=attrgetter("log_time_ns")):
                counts[raw.topic] += 1
                info = self.topics.get(raw.topic)
                resolver = self._resolvers.get(raw.codec)
                if not decode or (info is not None and info.undecoded_reason):
                    message: Any = bytes(raw.data)
                else:
                    try:
                        if resolver is not None:
                            message = resolver.decode(raw.data, raw.msgtype, raw.codec)
                        elif raw.codec == CODEC_JSON:
                            message = json.loads(bytes(raw.data))
                        else:
                            message = bytes(raw.data)
                    except Exception as err:  # one bad payload must not end the read
                        found.append(
                            ReadLoss(
                                LossKind.UNDECODABLE,
                                f"{raw.msgtype} message at {raw.log_time_ns} ns does not deserialise: {err}",
                                offset=raw.offset,
                                messages_lost=1,
                                topic=raw.topic,
                            )
                        )
                        continue
                yield LogMessage(raw.topic, raw.msgtype, raw.log_time_ns, message, raw.offset)
            if full:
                self._read = dict(counts)
                self._check_counts(self._read)
        finally:
            self._extend_losses(found)

    def _check_counts(self, read: dict[str, int]) -> None:
        mismatches = []
        for topic, info in self.topics.items():
            got = read.get(topic, 0)
            if info.expected_count is None or got == info.expected_count:
                continue
            if got < info.expected_count:
                reason = (
                    f"{topic}: read {got} of the {info.expected_count} messages the {self.count_source} lists"
                )
                lost: int | None = info.expected_count - got
            else:
                reason = (
                    f"{topic}: read {got} messages, the {self.count_source} lists only {info.expected_count}"
                )
                lost = 0
            mismatches.append(ReadLoss(LossKind.COUNT_MISMATCH, reason, messages_lost=lost, topic=topic))
        self._extend_losses(mismatches)

    def read_counts(self) -> dict[str, int]:
        """Messages actually read per topic; runs an undecoded counting pass if none was made yet."""
        if self._read is None:
            for _ in self.messages(decode=False):
                pass
        assert self._read is not None
        return dict(self._read)

    @property
    def message_count(self) -> int | None:
        """Total of the expected counts, None if some topic has none."""
        counts = [t.expected_count for t in self.topics.values()]
        return None if any(c is None for c in counts) else sum(c for c in counts if c is not None)

    def close(self) -> None:
        for part in self._parts:
            part.close()
        self._parts = []
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def __enter__(self) -> LogSource:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
