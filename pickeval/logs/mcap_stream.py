"""Reading MCAP files: any profile, intact or damaged, with every length and inflation bounded.

With an intact summary the chunk index drives the read; without one the records are walked from the
start (a streaming read: no footer needed), so a file cut short is recovered up to its last complete
chunk or record, and the cut is recorded with its byte offset. A chunk that cannot be read (damaged
compressed bytes, a length running past its record, more inflated bytes than it declares or than the
ceiling of :mod:`pickeval.logs.bounds` allows) is skipped and recorded with its offset and, where the
file's index says, how many messages it held; the other chunks are read as usual.

The records are parsed here rather than by the ``mcap`` library's readers: those trust the lengths
and sizes a file declares (``read(2**63)``, ``zstandard.decompress`` into the declared size).
"""

from __future__ import annotations

import itertools
import os
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from io import BytesIO
from typing import TYPE_CHECKING, BinaryIO

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, ChunkIndex, Message, Schema, Statistics
from mcap.summary import Summary

from pickeval.logs.bounds import (
    DEFAULT_MAX_CHUNK_BYTES,
    InflateLimitError,
    declared_refusal,
    inflate,
    read_at_most,
    supported,
)
from pickeval.logs.formats import MAGIC_MCAP
from pickeval.logs.msgtypes import normalise_msgtype
from pickeval.logs.ordering import Block, in_time_order
from pickeval.logs.raw import (
    CODEC_CDR,
    CODEC_JSON,
    CODEC_RAW,
    CODEC_ROS1,
    NO_DEFINITION,
    ChannelInfo,
    CorruptRecord,
    Definition,
    LossKind,
    RawMessage,
    ReadLoss,
    TruncatedRecord,
    Window,
    unknown_channel,
)

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path

_RECORD_HEAD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression name length
_FOOTER = struct.Struct("<BQQQI")  # opcode, length (20), summary start, summary offset start, crc
_MESSAGE_INDEX_HEAD = struct.Struct("<HI")  # channel id, entries length (16 bytes per message)
_CODECS = {"cdr": CODEC_CDR, "ros1": CODEC_ROS1, "json": CODEC_JSON}
_DEFINITION_FORMATS = {"ros2msg": "msg", "ros1msg": "msg", "ros2idl": "idl"}
# Errors the mcap library's record parsers raise on bytes that do not follow the format.
_DECODE_ERRORS = (McapError, ValueError, RuntimeError, EOFError, struct.error, KeyError, IndexError)


def _file_size(f: BinaryIO) -> int:
    return os.fstat(f.fileno()).st_size


def iter_top_records(f: BinaryIO) -> Iterator[tuple[int, int, bytes]]:
    """``(offset, opcode, body)`` of the data-section records, up to and including the footer."""
    size = _file_size(f)
    if f.read(len(MAGIC_MCAP)) != MAGIC_MCAP:
        raise McapError("not an MCAP file (bad magic)")
    while True:
        offset = f.tell()
        head = f.read(_RECORD_HEAD.size)
        if not head:
            raise TruncatedRecord(offset, f"file ends at byte {offset} without a footer")
        if len(head) < _RECORD_HEAD.size:
            raise TruncatedRecord(offset, f"file ends inside the record header at byte {offset}")
        opcode, length = _RECORD_HEAD.unpack(head)
        body = read_at_most(f, length, size - offset - _RECORD_HEAD.size)
        if len(body) < length:
            raise TruncatedRecord(
                offset,
                f"file ends inside the {_opcode_name(opcode)} record at byte {offset} "
                f"({len(body)} of {length} bytes)",
                opcode=opcode,
                partial=body,
            )
        yield offset, opcode, body
        if opcode == Opcode.FOOTER:
            return


def iter_records(data: bytes | memoryview) -> Iterator[tuple[int, int, bytes | memoryview]]:
    """``(position, opcode, body)`` of the records packed in ``data`` (a chunk's records, a summary).

    Raises :class:`TruncatedRecord` at the first record whose declared length runs past ``data``.
    """
    pos = 0
    while pos < len(data):
        if pos + _RECORD_HEAD.size > len(data):
            raise TruncatedRecord(pos, f"a record header at byte {pos} runs past the end")
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        start = pos + _RECORD_HEAD.size
        if length > len(data) - start:
            raise TruncatedRecord(
                pos,
                f"the {_opcode_name(opcode)} record at byte {pos} declares {length} bytes, "
                f"{len(data) - start} are left",
                opcode=opcode,
            )
        yield pos, opcode, data[start : start + length]
        pos = start + length


def chunk_records(body: bytes, offset: int, *, limit: int, cut: bool = False) -> tuple[str, list[object]]:
    """The compression name and the parsed records (schemas, channels, messages) of a chunk record.

    ``offset`` is the chunk's byte offset, for the reasons; ``limit`` the ceiling of inflated bytes.
    ``cut``: ``body`` is what is left of a chunk the file ends inside: its complete records are kept
    and nothing is raised. Otherwise raises :class:`CorruptRecord` saying what is wrong with it.
    """
    try:
        compression, data = _chunk_data(body, offset, limit=limit, cut=cut)
    except CorruptRecord:
        if cut:
            return "", []
        raise
    records: list[object] = []
    try:
        # Records are views into the inflated chunk, not copies of it: a message's payload (an image
        # of a megabyte) is then never copied between the chunk and its deserialiser.
        for pos, opcode, record_body in iter_records(memoryview(data)):
            if opcode == 0:
                # MCAP reserves opcode 0 as invalid: zeros where records belong (64 MiB of them were
                # 7 million empty records, 72 s of walking) end the chunk at the first.
                raise CorruptRecord(f"the record at byte {pos} of its records has opcode 0x00 (invalid)")
            try:
                record = _parse(opcode, record_body)
            except _DECODE_ERRORS as err:
                raise CorruptRecord(
                    f"the {_opcode_name(opcode)} record at byte {pos} of its records cannot be read: "
                    f"{err or type(err).__name__}"
                ) from err
            if record is not None:
                records.append(record)
    except (TruncatedRecord, CorruptRecord) as err:
        if not cut:
            raise CorruptRecord(f"chunk at byte {offset}: {err}") from err
    return compression, records


def _chunk_data(body: bytes, offset: int, *, limit: int, cut: bool) -> tuple[str, bytes]:
    """Chunk layout: start u64, end u64, uncompressed size u64, crc u32, compression (u32 + text),
    records length u64, records (compressed)."""
    head = _CHUNK_HEAD.size
    if len(body) < head:
        raise CorruptRecord(f"chunk record at byte {offset} is {len(body)} bytes, shorter than its header")
    _, _, declared, crc, name_length = _CHUNK_HEAD.unpack_from(body)
    if name_length > len(body) - head - 8:
        raise CorruptRecord(f"chunk at byte {offset}: its compression name runs past the record")
    compression = body[head : head + name_length].decode(errors="replace")
    (data_length,) = struct.unpack_from("<Q", body, head + name_length)
    start = head + name_length + 8
    if data_length > len(body) - start and not cut:
        raise CorruptRecord(
            f"chunk at byte {offset} declares {data_length} bytes of records, "
            f"its record holds {len(body) - start}"
        )
    if not supported(compression):
        raise CorruptRecord(f"chunk at byte {offset}: compression {compression!r} is not supported")
    refusal = None if cut else declared_refusal(declared, data_length, compression, limit=limit)
    if refusal:
        raise CorruptRecord(f"chunk at byte {offset} {refusal}")
    try:
        data = inflate(memoryview(body)[start : start + data_length], compression, limit=min(declared, limit))
    except InflateLimitError as err:
        if declared <= err.limit:
            reason = f"chunk at byte {offset} declares {declared} uncompressed bytes but inflates beyond that"
        elif err.limit == limit:
            reason = f"chunk at byte {offset} inflates beyond the ceiling of {limit} bytes (max_chunk_bytes)"
        else:  # a cut chunk, its declared size unchecked: the ratio to its compressed size bounds it
            reason = f"chunk at byte {offset} inflates beyond its bound of {err.limit} bytes"
        raise CorruptRecord(f"{reason}; inflating stopped there") from err
    except CorruptRecord as err:
        raise CorruptRecord(f"chunk at byte {offset}: {err}") from err
    if not cut:
        if len(data) != declared:
            raise CorruptRecord(
                f"chunk at byte {offset} inflates to {len(data)} bytes, it declares {declared}"
            )
        if crc and zlib.crc32(data) != crc:
            raise CorruptRecord(f"chunk at byte {offset} fails its CRC check: its bytes are damaged")
    return compression, data


class _BodyStream(ReadDataStream):
    """A record parser's stream over one record's body that refuses a field running past it.

    The ``mcap`` parsers read a length-prefixed field with ``read(n)`` and take a short read as the
    field; here a length beyond the body is a corrupt record instead of a silently shortened schema.
    """

    def __init__(self, body: bytes | memoryview) -> None:
        super().__init__(BytesIO(body))
        self._size = len(body)

    def read(self, length: int) -> bytes:
        if length > self._size - self.count:
            raise CorruptRecord(
                f"a field declares {length} bytes, {self._size - self.count} are left in its record"
            )
        return super().read(length)


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode-{opcode:#x}"


_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time; then the payload


def _parse(opcode: int, body: bytes | memoryview) -> Schema | Channel | Message | None:
    if opcode == Opcode.MESSAGE and len(body) >= _MESSAGE_HEAD.size:
        # What ``Message.read`` reads, without its copies: the payload stays a view on ``body``. The
        # header has no length in it, so nothing here can reach past the record.
        channel_id, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(body)
        return Message(
            channel_id=channel_id,
            sequence=sequence,
            log_time=log_time,
            publish_time=publish_time,
            # mcap types it bytes; every reader of a payload here takes any buffer (RawMessage.data)
            data=body[_MESSAGE_HEAD.size :],  # type: ignore[arg-type]
        )
    # The record parsers read from a stream over ``body`` alone: no length inside it reaches further.
    stream = _BodyStream(body)
    # mcap's ``read`` methods carry no return annotations: the record's type is stated here.
    record: Schema | Channel | Message | None = None
    if opcode == Opcode.SCHEMA:
        record = Schema.read(stream)
    elif opcode == Opcode.CHANNEL:
        record = Channel.read(stream)
    elif opcode == Opcode.MESSAGE:
        record = Message.read(stream, len(body))
    return record


def read_summary(path: Path, *, limit: int = DEFAULT_MAX_CHUNK_BYTES) -> tuple[Summary | None, str | None]:
    """The summary section and, when the file ends with a footer but its summary cannot be used
    (damaged, or larger than ``limit`` bytes), why; ``(None, None)`` when the file has no footer."""
    try:
        with path.open("rb") as f:
            return _read_summary(f, limit), None
    except _NoFooter:
        return None, None
    except (*_DECODE_ERRORS, OSError, TruncatedRecord, CorruptRecord) as err:
        return (
            None,
            f"the summary section cannot be used ({err or type(err).__name__}); the records were walked",
        )


class _NoFooter(Exception):
    """The file does not end with a footer: truncated, or written without one."""


def _read_summary(f: BinaryIO, limit: int) -> Summary | None:
    size = _file_size(f)
    footer_at = size - len(MAGIC_MCAP) - _FOOTER.size
    if footer_at < len(MAGIC_MCAP):
        raise _NoFooter
    f.seek(footer_at)
    tail = f.read(_FOOTER.size + len(MAGIC_MCAP))
    opcode, length, summary_start, _, _ = _FOOTER.unpack_from(tail)
    if tail[_FOOTER.size :] != MAGIC_MCAP or opcode != Opcode.FOOTER:
        raise _NoFooter
    if summary_start == 0:
        return None
    if length != _FOOTER.size - _RECORD_HEAD.size or not len(MAGIC_MCAP) <= summary_start <= footer_at:
        raise CorruptRecord(f"the footer points at byte {summary_start}, outside the file")
    if footer_at - summary_start > limit:
        raise CorruptRecord(f"it is {footer_at - summary_start} bytes, more than {limit} (max_chunk_bytes)")
    f.seek(summary_start)
    summary = Summary()
    for _, opcode, body in iter_records(f.read(footer_at - summary_start)):
        stream = _BodyStream(body)
        if opcode == Opcode.SCHEMA:
            schema = Schema.read(stream)
            summary.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(stream)
            summary.channels[channel.id] = channel
        elif opcode == Opcode.CHUNK_INDEX:
            summary.chunk_indexes.append(ChunkIndex.read(stream))
        elif opcode == Opcode.STATISTICS:
            summary.statistics = Statistics.read(stream)
    return summary


def _chunk_message_count(index: ChunkIndex) -> int:
    """Messages in a chunk, from the lengths of its message index records (15 bytes of header, 16 a
    message), which the chunk index locates."""
    ends = sorted(index.message_index_offsets.values())
    ends.append(index.chunk_start_offset + index.chunk_length + index.message_index_length)
    return sum(max(0, (end - start - 15) // 16) for start, end in itertools.pairwise(ends))


@dataclass
class McapStreamPart:
    """One MCAP file; messages come out in log-time order."""

    path: Path
    channels: list[ChannelInfo] = field(default_factory=list)
    compression: str | None = None
    start_ns: int | None = None
    end_ns: int | None = None
    losses: list[ReadLoss] = field(default_factory=list)
    message_compression: bool = False  # rosbag2 "message" compression: each payload is a zstd frame
    max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES  # ceiling of one chunk's (or message's) inflated size
    indexed: bool = False  # True when the summary's chunk index drove the read
    _schemas: dict[int, Schema] = field(default_factory=dict)
    _channels: dict[int, Channel] = field(default_factory=dict)
    _blocks: list[Block] = field(default_factory=list)
    _chunk_counts: dict[int, int] = field(default_factory=dict)  # chunk offset -> messages, from the index

    def __post_init__(self) -> None:
        summary, unusable = read_summary(self.path, limit=self.max_chunk_bytes)
        if summary is not None and summary.chunk_indexes and summary.statistics is not None:
            self._from_summary(summary)
        else:
            if unusable:
                self.losses.append(ReadLoss(LossKind.METADATA, unusable, file=self.path))
            self._prescan()

    def _from_summary(self, summary: Summary) -> None:
        self.indexed = True
        self._schemas = dict(summary.schemas)
        self._channels = dict(summary.channels)
        self._blocks = [
            Block(c.message_start_time, c.message_end_time, c.chunk_start_offset)
            for c in summary.chunk_indexes
        ]
        self._chunk_counts = {c.chunk_start_offset: _chunk_message_count(c) for c in summary.chunk_indexes}
        stats = summary.statistics
        assert stats is not None
        counts = stats.channel_message_counts
        if stats.message_count:
            self.start_ns, self.end_ns = stats.message_start_time, stats.message_end_time
        self.compression = ",".join(sorted({c.compression for c in summary.chunk_indexes} - {""})) or None
        self._make_channels({cid: counts.get(cid, 0) for cid in self._channels})

    def _note(self, record: object) -> None:
        if isinstance(record, Schema):
            self._schemas.setdefault(record.id, record)
        elif isinstance(record, Channel):
            self._channels.setdefault(record.id, record)

    def _prescan(self) -> None:
        """Walk every record: channels, time range and chunk list without a summary."""
        compressions: set[str] = set()
        times: list[int] = []
        seen = Counter[int]()
        chunks_read = 0
        data_complete = False  # the DataEnd record was reached: every message is before it
        lost_chunk: ReadLoss | None = None  # the unreadable chunk whose message indexes may follow
        with self.path.open("rb") as f:
            try:
                for offset, opcode, body in iter_top_records(f):
                    data_complete = data_complete or opcode == Opcode.DATA_END
                    if opcode == Opcode.MESSAGE_INDEX and lost_chunk is not None:
                        lost_chunk.messages_lost = (lost_chunk.messages_lost or 0) + _index_entries(body)
                        continue
                    lost_chunk = None
                    if data_complete:
                        continue  # the summary section: it repeats the schemas and channels read
                    messages = self._read_block(offset, opcode, body, self.losses)
                    if messages is None:
                        if opcode == Opcode.CHUNK:
                            lost_chunk = self.losses[-1]
                        continue
                    if opcode == Opcode.CHUNK:
                        chunks_read += 1
                        compressions.add(_chunk_compression(body))
                    if messages:
                        lo, hi = min(m.log_time for m in messages), max(m.log_time for m in messages)
                        self._blocks.append(Block(lo, hi, offset))
                        times += [lo, hi]
                        seen.update(m.channel_id for m in messages)
            except TruncatedRecord as err:
                recovered = ""
                if err.opcode == Opcode.CHUNK and (partial := self._partial_block(err.partial, err.offset)):
                    self._blocks.append(Block(partial[0].log_time, partial[-1].log_time, err.offset))
                    times += [m.log_time for m in partial]
                    seen.update(m.channel_id for m in partial)
                    recovered = f" and {len(partial)} messages of the cut chunk"
                if data_complete:
                    reason = f"{err}, in the summary section; every message of the data section was read"
                else:
                    reason = (
                        f"{err}; recovered the {chunks_read} complete chunks{recovered}, "
                        f"{sum(seen.values())} messages in all"
                    )
                lost = 0 if data_complete else None
                self.losses.append(
                    ReadLoss(
                        LossKind.TRUNCATED, reason, offset=err.offset, messages_lost=lost, file=self.path
                    )
                )
            except McapError as err:
                self.losses.append(ReadLoss(LossKind.UNREADABLE_FILE, str(err), offset=0, file=self.path))
        if times:
            self.start_ns, self.end_ns = min(times), max(times)
        self.compression = ",".join(sorted(compressions - {""})) or None
        self._make_channels({cid: None for cid in self._channels})

    def _read_block(
        self, offset: int, opcode: int, body: bytes, losses: list[ReadLoss]
    ) -> list[Message] | None:
        """Messages of one top-level record (a chunk or a lone message); None if it holds none or
        cannot be read (then the loss is in ``losses``)."""
        try:
            if opcode == Opcode.CHUNK:
                _, inner = chunk_records(body, offset, limit=self.max_chunk_bytes)
            elif (record := _parse(opcode, body)) is not None:
                inner = [record]
            else:
                return None
        except (CorruptRecord, *_DECODE_ERRORS) as err:
            text = str(err) or type(err).__name__
            reason = (
                text if opcode == Opcode.CHUNK else f"{_opcode_name(opcode)} record at byte {offset}: {text}"
            )
            lost = (
                self._chunk_counts.get(offset)
                if opcode == Opcode.CHUNK
                else 1
                if opcode == Opcode.MESSAGE
                else None
            )
            losses.append(
                ReadLoss(LossKind.UNREADABLE_CHUNK, reason, offset=offset, messages_lost=lost, file=self.path)
            )
            return None
        for item in inner:
            self._note(item)
        messages = [m for m in inner if isinstance(m, Message)]
        return messages if (messages or opcode == Opcode.CHUNK) else None

    def _partial_block(self, body: bytes, offset: int) -> list[Message]:
        _, records = chunk_records(body, offset, limit=self.max_chunk_bytes, cut=True)
        for record in records:
            self._note(record)
        return sorted((r for r in records if isinstance(r, Message)), key=lambda m: m.log_time)

    def _make_channels(self, counts: dict[int, int | None]) -> None:
        infos = []
        for cid, channel in sorted(self._channels.items()):
            schema = self._schemas.get(channel.schema_id)
            codec = _CODECS.get(channel.message_encoding, CODEC_RAW)
            if schema is not None:
                fmt = _DEFINITION_FORMATS.get(schema.encoding)
                definition = Definition(fmt, schema.data.decode(errors="replace")) if fmt else NO_DEFINITION
                msgtype = schema.name
            else:
                definition, msgtype = NO_DEFINITION, channel.message_encoding
            if codec in (CODEC_CDR, CODEC_ROS1):
                msgtype = normalise_msgtype(msgtype)
            infos.append(
                ChannelInfo(channel.topic, msgtype, codec, channel.message_encoding, definition, counts[cid])
            )
        self.channels = infos
        self._channel_infos = {cid: info for cid, info in zip(sorted(self._channels), infos, strict=True)}

    def _load(self, f: BinaryIO, size: int, offset: int, losses: list[ReadLoss]) -> list[Message]:
        """Messages of the chunk or message record at ``offset`` (an index's or the prescan's)."""
        head = b""
        if offset <= size - _RECORD_HEAD.size:
            f.seek(offset)
            head = f.read(_RECORD_HEAD.size)
        if len(head) < _RECORD_HEAD.size:
            losses.append(
                ReadLoss(
                    LossKind.UNREADABLE_CHUNK,
                    f"the index points at byte {offset}, past the end of the file ({size} bytes)",
                    offset=offset,
                    messages_lost=self._chunk_counts.get(offset),
                    file=self.path,
                )
            )
            return []
        opcode, length = _RECORD_HEAD.unpack(head)
        body = read_at_most(f, length, size - offset - _RECORD_HEAD.size)
        if opcode == Opcode.CHUNK and len(body) < length and not self.indexed:
            return self._partial_block(body, offset)  # the chunk cut by a truncation: its complete records
        if len(body) < length or opcode not in (Opcode.CHUNK, Opcode.MESSAGE):
            losses.append(
                ReadLoss(
                    LossKind.UNREADABLE_CHUNK,
                    f"the index points at a {_opcode_name(opcode)} record of {length} bytes at byte "
                    f"{offset}, not a chunk within the file ({size} bytes)",
                    offset=offset,
                    messages_lost=self._chunk_counts.get(offset),
                    file=self.path,
                )
            )
            return []
        return self._read_block(offset, opcode, body, losses) or []

    def _payload(self, m: Message, offset: int, losses: list[ReadLoss]) -> bytes | None:
        if not self.message_compression:
            return m.data
        try:
            return inflate(m.data, "zstd", limit=self.max_chunk_bytes)
        except CorruptRecord as err:
            losses.append(
                ReadLoss(
                    LossKind.UNDECODABLE,
                    f"compressed message at {m.log_time} ns in the chunk at byte {offset}: {err}",
                    offset=offset,
                    messages_lost=1,
                    file=self.path,
                )
            )
            return None

    def raw_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None, losses: list[ReadLoss]
    ) -> Iterator[RawMessage]:
        f = self.path.open("rb")
        size = _file_size(f)

        window = Window(topics, start_ns, end_ns)

        def load(block: Block) -> list[RawMessage]:
            if not window.overlaps(block.start_ns, block.end_ns):
                return []
            out = []
            for m in self._load(f, size, block.key, losses):
                info = self._channel_infos.get(m.channel_id)
                if info is None:
                    losses.append(unknown_channel("channel", m.channel_id, offset=block.key, file=self.path))
                    continue
                if not window.keeps(info.topic, m.log_time):
                    continue
                if (data := self._payload(m, block.key, losses)) is not None:
                    out.append(RawMessage(info.topic, info.msgtype, m.log_time, data, block.key, info.codec))
            return out

        with f:
            yield from in_time_order(self._blocks, load, lambda m: m.log_time_ns)

    def close(self) -> None:
        """Nothing is held open between reads."""


def _index_entries(body: bytes) -> int:
    if len(body) < _MESSAGE_INDEX_HEAD.size:
        return 0
    length: int
    _, length = _MESSAGE_INDEX_HEAD.unpack_from(body)
    return min(length, len(body) - _MESSAGE_INDEX_HEAD.size) // 16


def _chunk_compression(body: bytes) -> str:
    # Chunk: start u64, end u64, uncompressed size u64, crc u32, compression (u32 length + text).
    (size,) = struct.unpack_from("<I", body, 28)
    return body[32 : 32 + size].decode(errors="replace")
