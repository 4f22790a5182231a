"""Reading ROS 1 bags record by record, without their index: for truncated or unindexed bags.

rosbags' reader needs the index at the end of the file; a bag cut short by a crash or a failed copy
has none. This scanner walks the records from the start, keeps every complete chunk, and records where
and why it stopped. Format: http://wiki.ros.org/Bags/Format/2.0
"""

from __future__ import annotations

import contextlib
import os
import struct
from dataclasses import dataclass, field
from io import BytesIO
from typing import TYPE_CHECKING, BinaryIO

from pickeval.logs.bounds import (
    DEFAULT_MAX_CHUNK_BYTES,
    InflateLimitError,
    declared_refusal,
    inflate,
    read_at_most,
)
from pickeval.logs.formats import MAGIC_ROS1
from pickeval.logs.msgtypes import normalise_msgtype
from pickeval.logs.ordering import Block, in_time_order
from pickeval.logs.raw import (
    CODEC_ROS1,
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

OP_MSGDATA, OP_BAGHEADER, OP_INDEXDATA, OP_CHUNK, OP_CHUNKINFO, OP_CONNECTION = 2, 3, 4, 5, 6, 7
_UINT32 = struct.Struct("<I")


@dataclass
class Record:
    op: int
    fields: dict[str, bytes]
    data: bytes
    offset: int


def parse_fields(buf: bytes) -> dict[str, bytes]:
    fields: dict[str, bytes] = {}
    pos = 0
    while pos < len(buf):
        if pos + 4 > len(buf):
            raise CorruptRecord("header field length runs past the header")
        (size,) = _UINT32.unpack_from(buf, pos)
        pos += 4
        if pos + size > len(buf):
            raise CorruptRecord("header field runs past the header")
        name, sep, value = buf[pos : pos + size].partition(b"=")
        if not sep:
            raise CorruptRecord("header field without '='")
        fields[name.decode(errors="replace")] = value
        pos += size
    return fields


def _read_exact(f: BinaryIO, size: int, offset: int, what: str, left: int) -> bytes:
    data = read_at_most(f, size, left)
    if len(data) < size:
        raise TruncatedRecord(offset, f"file ends inside the {what} of the record at byte {offset}")
    return data


def _size(f: BinaryIO) -> int:
    if isinstance(f, BytesIO):
        return len(f.getbuffer())
    return os.fstat(f.fileno()).st_size


def iter_records(f: BinaryIO, base: int = 0) -> Iterator[Record]:
    """Records from the current position of ``f`` to its end; offsets are ``base`` + position.

    Header and data lengths are checked against the bytes left before they are read."""
    size = _size(f)
    while True:
        offset = base + f.tell()
        head = f.read(4)
        if not head:
            return
        if len(head) < 4:
            raise TruncatedRecord(
                offset, f"file ends inside the header length of the record at byte {offset}"
            )
        (header_len,) = _UINT32.unpack(head)
        header = _read_exact(f, header_len, offset, "header", size - f.tell())
        (data_len,) = _UINT32.unpack(_read_exact(f, 4, offset, "data length", size - f.tell()))
        fields = parse_fields(header)
        if "op" not in fields or len(fields["op"]) != 1:
            raise CorruptRecord(f"record at byte {offset} has no valid op field")
        data = read_at_most(f, data_len, size - f.tell())
        record = Record(fields["op"][0], fields, data, offset)
        if len(data) < data_len:
            detail = (
                f"file ends inside the data of the record at byte {offset} ({len(data)} of {data_len} bytes)"
            )
            raise TruncatedRecord(offset, detail, partial=record)
        yield record


def _partial_chunk_data(record: Record, limit: int) -> bytes:
    """What decompresses of a chunk whose end is missing (lz4 and bz2 decode block by block)."""
    compression = record.fields.get("compression", b"none").decode(errors="replace")
    if compression not in ("none", "lz4", "bz2"):
        return b""
    if "size" in record.fields:
        limit = min(limit, _uint32(record.fields, "size"))
    try:
        return inflate(record.data, compression, limit=limit)
    except CorruptRecord:
        return b""


def complete_records(data: bytes) -> list[Record]:
    """The records of ``data`` up to the first incomplete one."""
    records: list[Record] = []
    with contextlib.suppress(TruncatedRecord, CorruptRecord):
        for record in iter_records(BytesIO(data)):
            records.append(record)
    return records


def _field(fields: dict[str, bytes], name: str, size: int) -> bytes:
    """The first ``size`` bytes of a header field; a damaged header lacks it or holds fewer bytes."""
    value = fields.get(name, b"")
    if len(value) < size:
        what = "is missing" if name not in fields else f"has {len(value)} bytes"
        raise CorruptRecord(f"record header field {name!r} {what}, expected {size}")
    return value[:size]


def _uint32(fields: dict[str, bytes], name: str) -> int:
    return int(_UINT32.unpack(_field(fields, name, 4))[0])


def _uint64(fields: dict[str, bytes], name: str) -> int:
    return int(struct.unpack("<Q", _field(fields, name, 8))[0])


def _time_ns(fields: dict[str, bytes]) -> int:
    sec, nsec = struct.unpack("<II", _field(fields, "time", 8))
    return int(sec) * 1_000_000_000 + int(nsec)


def decompress_chunk(record: Record, *, limit: int = DEFAULT_MAX_CHUNK_BYTES) -> bytes:
    """A chunk's records, inflated as a stream never past the size it declares nor past ``limit``."""
    compression = record.fields.get("compression", b"none").decode(errors="replace")
    if compression not in ("none", "bz2", "lz4"):
        raise CorruptRecord(f"chunk compression {compression!r} is not supported (none, bz2, lz4)")
    declared = _uint32(record.fields, "size") if "size" in record.fields else None
    refusal = (
        None if declared is None else declared_refusal(declared, len(record.data), compression, limit=limit)
    )
    if refusal:
        raise CorruptRecord(f"chunk {refusal}")
    bound = limit if declared is None else declared
    try:
        return inflate(record.data, compression, limit=bound)
    except InflateLimitError as err:
        says = f"declares {declared} uncompressed bytes but " if declared is not None else ""
        raise CorruptRecord(f"chunk {says}inflates beyond {err.limit} bytes") from err


@dataclass
class _Connection:
    topic: str
    msgtype: str
    definition: str
    count: int = 0


@dataclass
class Ros1ScanPart:
    """A ROS 1 bag read by scanning its records. Messages come out in log-time order."""

    path: Path
    max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES  # see pickeval.logs.bounds
    channels: list[ChannelInfo] = field(default_factory=list)
    compression: str | None = None
    start_ns: int | None = None
    end_ns: int | None = None
    losses: list[ReadLoss] = field(default_factory=list)
    _connections: dict[int, _Connection] = field(default_factory=dict)
    _blocks: list[Block] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._prescan()

    def _add_connection(self, record: Record) -> None:
        conn_id = _uint32(record.fields, "conn")
        if conn_id in self._connections:
            return
        info = parse_fields(record.data)
        topic = record.fields.get("topic", info.get("topic", b"")).decode(errors="replace")
        msgtype = normalise_msgtype(info.get("type", b"").decode(errors="replace"))
        definition = info.get("message_definition", b"").decode(errors="replace")
        self._connections[conn_id] = _Connection(topic, msgtype, definition)

    def _block_messages(self, records: Iterator[Record]) -> list[tuple[int, int, bytes]]:
        """``(time, conn, data)`` of the message records in a chunk; connections are registered."""
        out = []
        for record in records:
            if record.op == OP_CONNECTION:
                self._add_connection(record)
            elif record.op == OP_MSGDATA:
                out.append((_time_ns(record.fields), _uint32(record.fields, "conn"), record.data))
        return out

    def _prescan(self) -> None:
        compressions: set[str] = set()
        index_pos = chunk_count = 0
        chunks_read = 0
        times: list[int] = []
        with self.path.open("rb") as f:
            if f.read(len(MAGIC_ROS1)) != MAGIC_ROS1:
                raise CorruptRecord("not a ROS 1 V2.0 bag (bad magic)")
            records = iter_records(f)
            try:
                for record in records:
                    if record.op == OP_BAGHEADER:
                        index_pos = _uint64(record.fields, "index_pos")
                        chunk_count = _uint32(record.fields, "chunk_count")
                    elif record.op == OP_CONNECTION:
                        self._add_connection(record)
                    elif record.op in (OP_CHUNK, OP_MSGDATA):
                        if record.offset >= index_pos > 0:
                            continue  # past the index: not expected, but never read twice
                        try:
                            messages = self._load(record)
                        except (CorruptRecord, OSError, ValueError, RuntimeError) as err:
                            self.losses.append(
                                ReadLoss(
                                    LossKind.UNREADABLE_CHUNK,
                                    f"chunk at byte {record.offset}: {err}",
                                    offset=record.offset,
                                    file=self.path,
                                )
                            )
                            continue
                        chunks_read += record.op == OP_CHUNK
                        if record.op == OP_CHUNK:
                            compressions.add(record.fields.get("compression", b"none").decode())
                        if messages:
                            first, last = min(m[0] for m in messages), max(m[0] for m in messages)
                            self._blocks.append(Block(first, last, record.offset))
                            times += [first, last]
                            for _, conn, _ in messages:
                                if conn in self._connections:
                                    self._connections[conn].count += 1
            except TruncatedRecord as err:
                total = f" of {chunk_count}" if chunk_count else ""
                recovered = ""
                if (
                    err.partial is not None
                    and err.partial.op == OP_CHUNK
                    and (partial := self._cut(err.partial))
                ):
                    times += [m[0] for m in partial]
                    self._blocks.append(Block(min(times[-len(partial) :]), max(times), err.offset))
                    for _, conn, _ in partial:
                        if conn in self._connections:
                            self._connections[conn].count += 1
                    recovered = f" and {len(partial)} messages of the cut chunk"
                every_chunk = chunk_count > 0 and chunks_read == chunk_count
                if every_chunk:
                    reason = f"{err}, in the index section; all {chunk_count} chunks were read"
                else:
                    reason = f"{err}; recovered the {chunks_read}{total} complete chunks before it{recovered}"
                self.losses.append(
                    ReadLoss(
                        LossKind.TRUNCATED,
                        reason,
                        offset=err.offset,
                        messages_lost=0 if every_chunk else None,
                        file=self.path,
                    )
                )
            except CorruptRecord as err:
                self.losses.append(
                    ReadLoss(LossKind.UNREADABLE_CHUNK, f"{err}; stopped reading there", file=self.path)
                )
        if index_pos == 0 and not any(loss.kind == LossKind.TRUNCATED for loss in self.losses):
            self.losses.append(
                ReadLoss(
                    LossKind.UNINDEXED,
                    "bag has no index (the recording was not closed); read by scanning its records, "
                    "messages written after the last complete chunk are missing",
                    file=self.path,
                )
            )
        named = sorted(c for c in compressions if c != "none")
        self.compression = ",".join(named) or None
        if times:
            self.start_ns, self.end_ns = min(times), max(times)
        self.channels = [
            ChannelInfo(c.topic, c.msgtype, CODEC_ROS1, "ros1", Definition("msg", c.definition), None)
            for c in self._connections.values()
        ]

    def _load(self, record: Record, *, cut: bool = False) -> list[tuple[int, int, bytes]]:
        """Messages of a chunk or message record; ``cut``: the chunk is the one a truncation ended."""
        if record.op == OP_MSGDATA:
            return [(_time_ns(record.fields), _uint32(record.fields, "conn"), record.data)]
        if cut:
            return self._block_messages(
                iter(complete_records(_partial_chunk_data(record, self.max_chunk_bytes)))
            )
        data = decompress_chunk(record, limit=self.max_chunk_bytes)
        try:
            return self._block_messages(iter_records(BytesIO(data)))
        except TruncatedRecord as err:
            raise CorruptRecord(f"chunk contents end inside a record ({err})") from err

    def _cut(self, record: Record) -> list[tuple[int, int, bytes]]:
        try:
            return self._load(record, cut=True)
        except (CorruptRecord, OSError, ValueError, RuntimeError, EOFError):
            return []

    def raw_messages(
        self, topics: Collection[str] | None, start_ns: int | None, end_ns: int | None, losses: list[ReadLoss]
    ) -> Iterator[RawMessage]:
        f = self.path.open("rb")
        window = Window(topics, start_ns, end_ns)

        def load(block: Block) -> list[RawMessage]:
            f.seek(block.key)
            try:
                messages = self._load(next(iter_records(f, 0)))
            except TruncatedRecord as err:
                messages = self._cut(err.partial) if err.partial else []
            out = []
            for time, conn_id, data in messages:
                conn = self._connections.get(conn_id)
                if conn is None:
                    losses.append(unknown_channel("connection", conn_id, offset=block.key, file=self.path))
                    continue
                if not window.keeps(conn.topic, time):
                    continue
                out.append(RawMessage(conn.topic, conn.msgtype, time, data, block.key, CODEC_ROS1))
            return out

        with f:
            yield from in_time_order(self._blocks, load, lambda m: m.log_time_ns)

    def close(self) -> None:
        """Nothing is held open between reads."""


def chunk_compressions(path: Path, positions: Collection[int]) -> set[str]:
    """Compression names of the chunks at ``positions`` (from a bag's index)."""
    names = set()
    with path.open("rb") as f:
        for pos in positions:
            f.seek(pos)
            try:
                record = next(iter_records(f, 0))
            except (StopIteration, TruncatedRecord, CorruptRecord):
                continue
            names.add(record.fields.get("compression", b"none").decode())
    return names


def encryption_reason(path: Path) -> str | None:
    """Why the V2.0 bag ``path`` cannot be read at all: its bag header names an encryptor (an empty
    file or another version never gets here: `pickeval.logs.formats.sniff_file` refuses those)."""
    with path.open("rb") as f:
        f.seek(len(MAGIC_ROS1))
        try:
            first = next(iter_records(f, 0), None)
        except (TruncatedRecord, CorruptRecord):
            return None  # damaged: the scanner recovers what it can
        if first is not None and first.op == OP_BAGHEADER and first.fields.get("encryptor"):
            encryptor = first.fields["encryptor"].decode(errors="replace")
            return f"the bag is encrypted ({encryptor}); decrypt it with the ROS tools first"
    return None
