"""Storage files read through rosbags' own readers: ROS 1 bags with an index and ``.db3`` files.

Each file is opened on its own (not through rosbags' directory reader): a bag directory's
``metadata.yaml`` is checked against its files by :mod:`pickeval.logs.bagdir` instead of silently
filtering what the storage holds.
"""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING, Any

from rosbags.interfaces import MessageDefinitionFormat
from rosbags.rosbag1 import Reader as Ros1Reader
from rosbags.rosbag1.reader import decompressors as ros1_decompressors
from rosbags.rosbag2 import Reader as Ros2Reader

from pickeval.logs.bounds import DEFAULT_MAX_CHUNK_BYTES, bounded_decompressor, inflate
from pickeval.logs.msgtypes import normalise_msgtype
from pickeval.logs.raw import (
    CODEC_CDR,
    CODEC_ROS1,
    NO_DEFINITION,
    ChannelInfo,
    CorruptRecord,
    Definition,
    LossKind,
    RawMessage,
    ReadLoss,
)
from pickeval.logs.ros1_stream import chunk_compressions

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path

    from rosbags.interfaces import Connection

_NO_MESSAGES_START = 2**63 - 1
_DEFINITION_FORMATS = {MessageDefinitionFormat.MSG: "msg", MessageDefinitionFormat.IDL: "idl"}


def _definition(connection: Connection) -> Definition:
    fmt = _DEFINITION_FORMATS.get(connection.msgdef.format)
    return Definition(fmt, connection.msgdef.data) if fmt else NO_DEFINITION


def _bound_chunks(reader: Any, limit: int) -> None:
    """Make rosbags inflate every ROS 1 chunk as a stream, never past ``limit`` bytes.

    rosbags keeps one decompressor per chunk (its own ``decompressors``, which inflate a chunk whole,
    whatever it turns out to hold); each is replaced by the bounded one of the same compression, so a
    chunk that inflates beyond the bound ends the file's read with a loss instead of taking memory.
    """
    names = {id(function): name for name, function in ros1_decompressors.items()}
    chunks = reader.chunks
    for position, chunk in list(chunks.items()):
        name = names.get(id(chunk.decompressor))
        if name is None:  # pragma: no cover - a rosbags release with other chunk records
            msg = f"rosbags gave chunk at byte {position} a decompressor pickeval does not know"
            raise CorruptRecord(msg)
        if name != "none":  # stored bytes are bounded by the file already
            chunks[position] = chunk._replace(decompressor=bounded_decompressor(name, limit=limit))


class RosbagsPart:
    """One storage file opened with rosbags; raises rosbags' ``ReaderError`` when it cannot."""

    def __init__(
        self, path: Path, *, message_compression: bool = False, max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES
    ) -> None:
        self.path = path
        self._max_chunk_bytes = max_chunk_bytes
        self.losses: list[ReadLoss] = []
        self._ros1 = path.suffix == ".bag"
        self._message_compression = message_compression
        reader: Any = Ros1Reader(path) if self._ros1 else Ros2Reader(path)
        reader.open()
        self._reader = reader
        self.compression: str | None = None
        if self._ros1:
            _bound_chunks(reader, max_chunk_bytes)
            # The chunk index counts messages per connection: the file's own summary.
            index_counts: Counter[int] = Counter()
            for info in reader.chunk_infos:
                index_counts.update(info.connection_counts)
            expected = {c.id: index_counts.get(c.id, 0) for c in reader.connections}
            names = chunk_compressions(path, [c.pos for c in reader.chunk_infos[:8]])
            self.compression = ",".join(sorted(names - {"none"})) or None
            codec = CODEC_ROS1
        else:
            expected = {c.id: c.msgcount for c in reader.connections}
            codec = CODEC_CDR
        self._connections: list[Connection] = list(reader.connections)
        self.channels = [
            ChannelInfo(
                c.topic,
                normalise_msgtype(c.msgtype),
                codec,
                "ros1" if self._ros1 else getattr(c.ext, "serialization_format", "cdr"),
                _definition(c),
                expected[c.id],
            )
            for c in self._connections
        ]
        has_messages = reader.message_count > 0 and reader.start_time != _NO_MESSAGES_START
        self.start_ns: int | None = reader.start_time if has_messages else None
        self.end_ns: int | None = reader.end_time if has_messages else None

    def raw_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None, losses: list[ReadLoss]
    ) -> Iterator[RawMessage]:
        connections = [c for c in self._connections if topics is None or c.topic in topics]
        if not connections:
            return
        codec = CODEC_ROS1 if self._ros1 else CODEC_CDR
        types = {c.id: normalise_msgtype(c.msgtype) for c in connections}
        try:
            for connection, timestamp, data in self._reader.messages(
                connections=connections, start=start_ns, stop=end_ns
            ):
                payload: bytes | memoryview = data
                if self._message_compression:
                    try:
                        # Streamed and bounded: a compressed message may be a bomb, and rosbag2
                        # writers do not always record the content size in the frame.
                        payload = inflate(data, "zstd", limit=self._max_chunk_bytes)
                    except CorruptRecord as err:
                        losses.append(
                            ReadLoss(
                                LossKind.UNDECODABLE,
                                f"compressed message at {timestamp} ns on {connection.topic}: {err}",
                                messages_lost=1,
                                topic=connection.topic,
                                file=self.path,
                            )
                        )
                        continue
                yield RawMessage(connection.topic, types[connection.id], timestamp, payload, None, codec)
        except Exception as err:  # a damaged file ends this file's read, not the log's
            losses.append(
                ReadLoss(
                    LossKind.UNREADABLE_CHUNK, f"reading stopped: {type(err).__name__}: {err}", file=self.path
                )
            )

    def close(self) -> None:
        self._reader.close()
