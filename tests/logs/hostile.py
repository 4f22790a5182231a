"""Building damaged and hostile logs for the adversarial tests: a valid log, then byte surgery.

`write_chunked_mcap` writes a ROS 2 MCAP file with many small chunks with the ``mcap`` library's writer;
`mcap_chunks` locates its chunk records and their fields, so a test can overwrite one field or one
chunk's compressed bytes with :mod:`struct` and say exactly which chunk it damaged.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from pickeval.schemas.typestore import ros2_typestore
from tests.support.logs import ATTEMPT, IMAGE, PERIOD_NS, START_NS, WrittenLog, make_attempt

if TYPE_CHECKING:
    from pathlib import Path

ATTEMPT_TYPE = "pickeval_msgs/msg/PickAttempt"
BLOB_TYPE = "std_msgs/msg/UInt8MultiArray"
_COMPRESSIONS = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}
_MAGIC = b"\x89MCAP0\r\n"
_SKIPPABLE_FRAME = 0x184D2A50  # zstd and lz4 skip such frames: padding that keeps a chunk's length


def write_chunked_mcap(
    path: Path,
    *,
    attempts: int = 160,
    chunk_size: int = 2_000,
    compression: str = "zstd",
    blob_bytes: int = 0,
) -> WrittenLog:
    """A ROS 2 MCAP file of ``attempts`` attempts in chunks of about ``chunk_size`` bytes.

    ``blob_bytes``: each attempt is followed by a message of that many incompressible bytes on
    :data:`IMAGE`, which makes the compressed chunks large enough to be replaced in place.
    """
    store = ros2_typestore()
    rng = np.random.default_rng(7)
    log = WrittenLog(path, {ATTEMPT: attempts}, {ATTEMPT: ATTEMPT_TYPE})
    with path.open("wb") as f:
        writer = McapWriter(f, chunk_size=chunk_size, compression=_COMPRESSIONS[compression])
        writer.start(profile="ros2", library="pickeval-tests")
        text, _ = store.generate_msgdef(ATTEMPT_TYPE, ros_version=2)
        schema = writer.register_schema(name=ATTEMPT_TYPE, encoding="ros2msg", data=text.encode())
        channel = writer.register_channel(topic=ATTEMPT, message_encoding="cdr", schema_id=schema)
        blob_channel = 0
        if blob_bytes:
            blob_text, _ = store.generate_msgdef(BLOB_TYPE, ros_version=2)
            blob_schema = writer.register_schema(name=BLOB_TYPE, encoding="ros2msg", data=blob_text.encode())
            blob_channel = writer.register_channel(topic=IMAGE, message_encoding="cdr", schema_id=blob_schema)
            log.counts[IMAGE] = attempts
            log.types[IMAGE] = BLOB_TYPE
        for i in range(attempts):
            ns = START_NS + i * PERIOD_NS
            data = store.serialize_cdr(make_attempt(store, i, ns), ATTEMPT_TYPE)
            writer.add_message(channel, log_time=ns, publish_time=ns, data=bytes(data))
            log.times.setdefault(ATTEMPT, []).append(ns)
            log.payloads.setdefault(ATTEMPT, []).append(i)
            if blob_bytes:
                blob = store.types[BLOB_TYPE](
                    layout=store.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
                    data=rng.integers(0, 256, blob_bytes, dtype=np.uint8),
                )
                payload = store.serialize_cdr(blob, BLOB_TYPE)
                writer.add_message(blob_channel, log_time=ns + 1, publish_time=ns + 1, data=bytes(payload))
        writer.finish()  # type: ignore[no-untyped-call]  # mcap's Writer.finish has no annotations
    return log


@dataclass(frozen=True)
class ChunkAt:
    """Where one chunk record's fields are in its file (absolute byte offsets)."""

    offset: int  # the record's opcode byte: what a ReadLoss names
    length: int  # the record's declared length
    start_ns: int
    end_ns: int
    compression: str
    data_at: int  # the compressed records
    data_length: int

    @property
    def length_at(self) -> int:  # the record length u64
        return self.offset + 1

    @property
    def uncompressed_size_at(self) -> int:
        return self.offset + 9 + 16

    @property
    def crc_at(self) -> int:
        return self.offset + 9 + 24

    @property
    def data_length_at(self) -> int:  # the records length u64, just before the records
        return self.data_at - 8


def mcap_chunks(path: Path) -> list[ChunkAt]:
    """The chunk records of an MCAP file's data section, in file order."""
    data = path.read_bytes()
    assert data.startswith(_MAGIC)
    chunks = []
    pos = len(_MAGIC)
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:
            start, end, _, _, name_length = struct.unpack_from("<QQQII", data, pos + 9)
            name = data[pos + 41 : pos + 41 + name_length].decode()
            (data_length,) = struct.unpack_from("<Q", data, pos + 41 + name_length)
            chunks.append(ChunkAt(pos, length, start, end, name, pos + 49 + name_length, data_length))
        if opcode in (0x0F, 0x02):  # data end, footer
            break
        pos += 9 + length
    return chunks


def put(path: Path, at: int, fmt: str, *values: int) -> None:
    """Overwrite the bytes at ``at`` with ``struct.pack(fmt, *values)``."""
    with path.open("r+b") as f:
        f.seek(at)
        f.write(struct.pack(fmt, *values))


def replace_chunk_data(path: Path, chunk: ChunkAt, frame: bytes) -> None:
    """Put ``frame`` in place of ``chunk``'s compressed records, padded with a skippable frame so the
    chunk keeps its length (and the file's index stays right)."""
    pad = chunk.data_length - len(frame) - 8
    assert pad >= 0, f"chunk of {chunk.data_length} bytes is too small for a frame of {len(frame)}"
    with path.open("r+b") as f:
        f.seek(chunk.data_at)
        f.write(frame + struct.pack("<II", _SKIPPABLE_FRAME, pad) + b"\0" * pad)
