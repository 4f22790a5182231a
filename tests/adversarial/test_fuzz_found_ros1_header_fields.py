"""Found by ``make fuzz`` (ros1): a ROS 1 record header that lacks a field the scanner needs (a message's
``time`` or ``conn``, the bag header's ``chunk_count``), or holds it in fewer bytes than its type, raised
KeyError or struct.error out of ``open_log`` with a traceback.

Guaranteed: such a record is a damaged record like any other. Inside a chunk it makes that chunk an
``unreadable_chunk`` loss naming the field, and the other chunks are read; in the bag header it ends the
scan with a loss saying so. Never an exception that is not a ``LogReadError``.
"""

from __future__ import annotations

import struct
from io import BytesIO
from typing import TYPE_CHECKING

import pytest

from pickeval.logs.reader import open_log
from pickeval.logs.ros1_stream import OP_CHUNK, iter_records
from tests.support.logs import ATTEMPT, write_ros1_bag

if TYPE_CHECKING:
    from pathlib import Path

MAGIC = b"#ROSBAG V2.0\n"


def _attempts_and_losses(path: Path) -> tuple[list[int], list[str]]:
    with open_log(path) as src:
        ids = [m.message.attempt_id for m in src.messages() if m.topic == ATTEMPT]
        return ids, [f"{loss.kind}: {loss.reason}" for loss in src.losses]


def _without_field(path: Path, field: bytes, chunk: int, *, cut: bool = False) -> None:
    """Renames ``field`` of the message record in chunk ``chunk`` (same length, so every length stays
    true) and drops the index, so that rosbags refuses the bag and the scanner reads it; ``cut``: the
    file also ends inside that chunk (the fuzzer's input)."""
    data = bytearray(path.read_bytes())
    records = list(iter_records(BytesIO(bytes(data[len(MAGIC) :])), base=len(MAGIC)))
    index_pos = struct.unpack("<Q", records[0].fields["index_pos"])[0]
    target = [r for r in records if r.op == OP_CHUNK][chunk]
    start = data.index(target.data, target.offset)
    size = 8 if field == b"time" else 4
    at = start + target.data.rindex(struct.pack("<I", len(field) + 1 + size) + field + b"=")
    data[at + 4 : at + 4 + len(field)] = b"X" * len(field)
    path.write_bytes(bytes(data[: at + 40] if cut else data[:index_pos]))


@pytest.mark.parametrize("field", [b"time", b"conn"])
def test_a_message_record_without_its_field_loses_its_chunk_only(tmp_path: Path, field: bytes) -> None:
    log = write_ros1_bag(tmp_path / "cell.bag", attempts=6, images=0, chunk_threshold=1)
    _without_field(log.path, field, chunk=3)
    ids, losses = _attempts_and_losses(log.path)
    (damaged,) = [loss for loss in losses if f"record header field {field.decode()!r} is missing" in loss]
    assert damaged.startswith("unreadable_chunk"), losses
    assert ids == [0, 1, 2, 4, 5]  # the other chunks are read


def test_a_cut_chunk_whose_message_lacks_its_time_is_a_truncation(tmp_path: Path) -> None:
    """The fuzzer's input: the file ends inside the one chunk, after a message record without ``time``."""
    log = write_ros1_bag(tmp_path / "cell.bag", attempts=6, images=0)  # one chunk
    data = bytearray(log.path.read_bytes())
    key = struct.pack("<I", len(b"time=") + 8) + b"time="
    stamps = [i for i in range(len(data)) if data.startswith(key, i)]
    data[stamps[3] + 4 : stamps[3] + 8] = b"XXXX"  # the fourth message record of the chunk
    log.path.write_bytes(bytes(data[: stamps[5] + 20]))  # and the file ends inside the sixth
    ids, losses = _attempts_and_losses(log.path)
    (loss,) = [loss for loss in losses if loss.startswith("truncated")]
    assert "recovered the 0 of 1 complete chunks" in loss
    assert ids == []


def test_a_bag_header_with_a_short_chunk_count_is_a_loss_not_a_traceback(tmp_path: Path) -> None:
    log = write_ros1_bag(tmp_path / "cell.bag", attempts=4, images=0, chunk_threshold=1)
    data = log.path.read_bytes()
    header = next(iter_records(BytesIO(data[len(MAGIC) :])))
    fields = dict(header.fields, chunk_count=header.fields["chunk_count"][:2])
    raw = b"".join(struct.pack("<I", len(k) + 1 + len(v)) + k.encode() + b"=" + v for k, v in fields.items())
    padding = header.data + b" " * 2  # the record keeps its length: the next record stays where it was
    record = struct.pack("<I", len(raw)) + raw + struct.pack("<I", len(padding)) + padding
    end = (
        len(MAGIC) + 4 + sum(4 + len(k) + 1 + len(v) for k, v in header.fields.items()) + 4 + len(header.data)
    )
    assert len(record) == end - len(MAGIC)
    log.path.write_bytes(MAGIC + record + data[end:])
    _, losses = _attempts_and_losses(log.path)
    assert any("record header field 'chunk_count' has 2 bytes, expected 4" in loss for loss in losses), losses
