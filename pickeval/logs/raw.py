"""The storage layer's vocabulary: undecoded messages, channels and recorded losses.

Every storage backend (rosbags readers, the streaming MCAP reader, the ROS 1 record scanner) speaks in
these terms; :mod:`pickeval.logs.source` merges the backends and decodes the payloads.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any, Protocol

from pickeval.errors import LogReadError

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path

# Payload codecs: how the bytes of a message are to be decoded.
CODEC_CDR = "cdr"  # ROS 2 serialisation
CODEC_ROS1 = "ros1"  # ROS 1 serialisation
CODEC_JSON = "json"
CODEC_RAW = "raw"  # no decoder: the bytes are handed on as they are


class TruncatedRecord(LogReadError):
    """The file ends inside a record at ``offset``; ``partial`` holds what of that record is there
    (its bytes for MCAP, the parsed record for ROS 1 when its header was complete)."""

    def __init__(self, offset: int, detail: str, *, opcode: int | None = None, partial: Any = None) -> None:
        super().__init__(detail)
        self.offset = offset
        self.opcode = opcode
        self.partial = partial


class CorruptRecord(LogReadError):
    """A record's bytes do not follow the format (bad field, bad magic, unsupported compression)."""


class LossKind(StrEnum):
    """What kind of loss a `ReadLoss` records (its text is also the ``kind`` of the quarantine row)."""

    TRUNCATED = "truncated"  # the file ends inside a record
    UNINDEXED = "unindexed"  # a ROS 1 bag without its index, read record by record
    UNREADABLE_CHUNK = "unreadable_chunk"  # a chunk that cannot be read or inflated; the rest is read
    UNDECODABLE = "undecodable"  # a message whose payload does not deserialise
    COUNT_MISMATCH = "count_mismatch"  # the messages read differ from the file's own counts
    METADATA = "metadata"  # bag metadata unusable or disagreeing with the storage files
    UNREADABLE_FILE = "unreadable_file"  # a storage file of a bag that cannot be read at all


@dataclass
class ReadLoss:
    """Something that could not be read, or a count that disagrees with the file's own metadata.

    kinds: ``truncated`` (file ends inside a record), ``unreadable_chunk``, ``undecodable`` (a message
    whose payload does not deserialise), ``count_mismatch`` (read count differs from metadata/summary),
    ``metadata`` (bag metadata unusable or disagreeing with the storage files), ``unreadable_file``.
    """

    kind: LossKind
    reason: str
    offset: int | None = None
    messages_lost: int | None = None
    topic: str | None = None
    file: Path | None = None


@dataclass(frozen=True)
class Definition:
    """A message type definition as embedded in a log: ``format`` is ``msg``, ``idl`` or ``none``."""

    format: str
    text: str


NO_DEFINITION = Definition("none", "")


@dataclass(frozen=True)
class ChannelInfo:
    """One channel (connection) of a storage file."""

    topic: str
    msgtype: str  # as written in the file; normalised by the reader
    codec: str
    encoding: str  # the file's own name for the message encoding (cdr, ros1, json, protobuf, ...)
    definition: Definition
    expected_count: int | None  # from the file's index or summary, None if it has none


@dataclass(frozen=True, slots=True)
class RawMessage:
    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes | memoryview
    offset: int | None
    codec: str


class StoragePart(Protocol):
    """One readable unit: a storage file, or a set of files a single reader handles."""

    path: Path
    channels: list[ChannelInfo]
    compression: str | None
    start_ns: int | None
    end_ns: int | None
    losses: list[ReadLoss]  # found when opening; losses found while reading go to the caller's list

    def raw_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None, losses: list[ReadLoss]
    ) -> Iterator[RawMessage]:
        """Messages of ``topics`` (all if None) with ``start_ns <= log time < end_ns``."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class Window:
    """Which messages a read asks for: topics (None: all) and log times in ``[start_ns, end_ns)``."""

    topics: Collection[str] | None = None
    start_ns: int | None = None
    end_ns: int | None = None

    def overlaps(self, first_ns: int, last_ns: int) -> bool:
        """Whether a block of messages logged from ``first_ns`` to ``last_ns`` can hold any asked for."""
        return not (
            (self.start_ns is not None and last_ns < self.start_ns)
            or (self.end_ns is not None and first_ns >= self.end_ns)
        )

    def keeps(self, topic: str, log_time_ns: int) -> bool:
        return (
            (self.topics is None or topic in self.topics)
            and (self.start_ns is None or log_time_ns >= self.start_ns)
            and (self.end_ns is None or log_time_ns < self.end_ns)
        )


def unknown_channel(what: str, channel_id: int, *, offset: int, file: Path) -> ReadLoss:
    """The loss of one message whose channel (MCAP) or connection (ROS 1) the file never declared."""
    reason = f"message of unknown {what} {channel_id}"
    return ReadLoss(LossKind.UNDECODABLE, reason, offset=offset, messages_lost=1, file=file)
