"""Reading MCAP files with the ``mcap`` library: any profile, and damaged files.

Used for MCAP files whose profile is not ``ros2`` (json, protobuf, ros1...) and for ROS 2 MCAP files
that rosbags refuses (no summary, truncated). With an intact summary the chunk index is used; without
one the records are walked from the start (a streaming read: no footer needed), so a file cut short
is recovered up to its last complete chunk or record, and the cut is recorded with its byte offset.
"""

from __future__ import annotations

import struct
from collections import Counter
from dataclasses import dataclass, field
from io import BytesIO
from typing import TYPE_CHECKING, BinaryIO

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import breakup_chunk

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
    Definition,
    RawMessage,
    ReadLoss,
    TruncatedRecord,
)

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path

    from mcap.records import McapRecord
    from mcap.summary import Summary

_RECORD_HEAD = struct.Struct("<BQ")
_CODECS = {"cdr": CODEC_CDR, "ros1": CODEC_ROS1, "json": CODEC_JSON}
_DEFINITION_FORMATS = {"ros2msg": "msg", "ros1msg": "msg", "ros2idl": "idl"}
# Errors a damaged chunk or record raises from the mcap library and the decompressors.
_DECODE_ERRORS = (McapError, ValueError, RuntimeError, EOFError, struct.error, KeyError, IndexError)


def iter_top_records(f: BinaryIO) -> Iterator[tuple[int, int, bytes]]:
    """``(offset, opcode, body)`` of the data-section records, up to and including the footer."""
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
        body = f.read(length)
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


def _partial_chunk_records(body: bytes) -> list[McapRecord]:
    """The complete records at the start of a chunk whose end is missing.

    Chunk layout: start u64, end u64, uncompressed size u64, crc u32, compression (u32 + text),
    records length u64, records. zstd and lz4 frames decompress incrementally, so the records
    before the cut survive.
    """
    if len(body) < 32:
        return []
    (size,) = struct.unpack_from("<I", body, 28)
    compression = body[32 : 32 + size].decode(errors="replace")
    data = body[32 + size + 8 :]
    out: bytes
    if compression == "zstd":
        out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
    elif compression == "lz4":
        out = lz4.frame.LZ4FrameDecompressor().decompress(data)
    elif compression == "":
        out = data
    else:
        return []
    records: list[McapRecord] = []
    pos = 0
    while pos + _RECORD_HEAD.size <= len(out):
        opcode, length = _RECORD_HEAD.unpack_from(out, pos)
        end = pos + _RECORD_HEAD.size + length
        if end > len(out):
            break
        if (record := _parse(opcode, out[pos + _RECORD_HEAD.size : end])) is not None:
            records.append(record)
        pos = end
    return records


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.lower()
    except ValueError:
        return f"opcode-{opcode:#x}"


def _parse(opcode: int, body: bytes) -> McapRecord | None:
    stream = ReadDataStream(BytesIO(body))
    if opcode == Opcode.SCHEMA:
        return Schema.read(stream)
    if opcode == Opcode.CHANNEL:
        return Channel.read(stream)
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    if opcode == Opcode.CHUNK:
        return Chunk.read(stream)
    return None


def read_summary(path: Path) -> Summary | None:
    """The summary section, or None when the file has none or it cannot be read (e.g. truncated)."""
    try:
        with path.open("rb") as f:
            return make_reader(f).get_summary()
    except (*_DECODE_ERRORS, OSError):
        return None


@dataclass
class McapStreamPart:
    """One MCAP file read through the ``mcap`` library; messages come out in log-time order."""

    path: Path
    channels: list[ChannelInfo] = field(default_factory=list)
    compression: str | None = None
    start_ns: int | None = None
    end_ns: int | None = None
    losses: list[ReadLoss] = field(default_factory=list)
    message_compression: bool = False  # rosbag2 "message" compression: each payload is a zstd frame
    indexed: bool = False  # True when the summary's chunk index drove the read
    _schemas: dict[int, Schema] = field(default_factory=dict)
    _channels: dict[int, Channel] = field(default_factory=dict)
    _blocks: list[Block] = field(default_factory=list)

    def __post_init__(self) -> None:
        summary = read_summary(self.path)
        if summary is not None and summary.chunk_indexes and summary.statistics is not None:
            self._from_summary(summary)
        else:
            self._prescan()

    def _from_summary(self, summary: Summary) -> None:
        self.indexed = True
        self._schemas = dict(summary.schemas)
        self._channels = dict(summary.channels)
        self._blocks = [
            Block(c.message_start_time, c.message_end_time, c.chunk_start_offset)
            for c in summary.chunk_indexes
        ]
        stats = summary.statistics
        assert stats is not None
        counts = stats.channel_message_counts
        if stats.message_count:
            self.start_ns, self.end_ns = stats.message_start_time, stats.message_end_time
        self.compression = ",".join(sorted({c.compression for c in summary.chunk_indexes} - {""})) or None
        self._make_channels({cid: counts.get(cid, 0) for cid in self._channels})

    def _note(self, record: McapRecord) -> None:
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
        with self.path.open("rb") as f:
            try:
                for offset, opcode, body in iter_top_records(f):
                    data_complete = data_complete or opcode == Opcode.DATA_END
                    messages = self._read_block(offset, opcode, body, self.losses)
                    if messages is None:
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
                if err.opcode == Opcode.CHUNK and (partial := self._partial_block(err.partial)):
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
                    ReadLoss("truncated", reason, offset=err.offset, messages_lost=lost, file=self.path)
                )
            except McapError as err:
                self.losses.append(ReadLoss("unreadable_file", str(err), offset=0, file=self.path))
        if times:
            self.start_ns, self.end_ns = min(times), max(times)
        self.compression = ",".join(sorted(compressions - {""})) or None
        self._make_channels({cid: None for cid in self._channels})

    def _read_block(
        self, offset: int, opcode: int, body: bytes, losses: list[ReadLoss]
    ) -> list[Message] | None:
        """Messages of one top-level record (a chunk or a lone message); None if it holds none."""
        try:
            record = _parse(opcode, body)
            if isinstance(record, Chunk):
                inner = breakup_chunk(record)
            elif record is None:
                return None
            else:
                inner = [record]
        except _DECODE_ERRORS as err:
            losses.append(
                ReadLoss(
                    "unreadable_chunk",
                    f"{_opcode_name(opcode)} record at byte {offset} cannot be read: "
                    f"{err or type(err).__name__}",
                    offset=offset,
                    file=self.path,
                )
            )
            return None
        for item in inner:
            self._note(item)
        messages = [m for m in inner if isinstance(m, Message)]
        return messages if (messages or opcode == Opcode.CHUNK) else None

    def _partial_block(self, body: bytes) -> list[Message]:
        try:
            records = _partial_chunk_records(body)
        except _DECODE_ERRORS:
            return []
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

    def raw_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None, losses: list[ReadLoss]
    ) -> Iterator[RawMessage]:
        f = self.path.open("rb")

        def load(block: Block) -> list[RawMessage]:
            if (start_ns is not None and block.end_ns < start_ns) or (
                end_ns is not None and block.start_ns >= end_ns
            ):
                return []
            f.seek(block.key)
            opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
            body = f.read(length)
            if len(body) < length:  # the chunk cut by a truncation: its complete records only
                messages = self._partial_block(body)
            else:
                messages = self._read_block(block.key, opcode, body, losses) or []
            out = []
            for m in messages:
                info = self._channel_infos.get(m.channel_id)
                if info is None:
                    losses.append(
                        ReadLoss(
                            "undecodable",
                            f"message of unknown channel {m.channel_id}",
                            offset=block.key,
                            messages_lost=1,
                            file=self.path,
                        )
                    )
                    continue
                if topics is not None and info.topic not in topics:
                    continue
                if (start_ns is not None and m.log_time < start_ns) or (
                    end_ns is not None and m.log_time >= end_ns
                ):
                    continue
                data = (
                    zstandard.ZstdDecompressor().decompressobj().decompress(m.data)
                    if self.message_compression
                    else m.data
                )
                out.append(RawMessage(info.topic, info.msgtype, m.log_time, data, block.key, info.codec))
            return out

        with f:
            yield from in_time_order(self._blocks, load, lambda m: m.log_time_ns)

    def close(self) -> None:
        """Nothing is held open between reads."""


def _chunk_compression(body: bytes) -> str:
    # Chunk: start u64, end u64, uncompressed size u64, crc u32, compression (u32 length + text).
    (size,) = struct.unpack_from("<I", body, 28)
    return body[32 : 32 + size].decode(errors="replace")
