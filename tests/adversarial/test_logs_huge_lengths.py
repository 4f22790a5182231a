"""Threat: a length field declaring far more bytes than the file holds (64 GB, 1 TB, 2^63): a
record's length, a chunk's compressed or uncompressed size, a message's length inside a chunk, a
schema's data length, the offset a chunk index points at.

Guaranteed: no length reaches ``read()`` or an allocation unchecked. Each is compared with the bytes
left in the file or in its enclosing record first, and the record is reported as truncated (the file
ends inside it) or corrupt: a ReadLoss with its byte offset, never a ``MemoryError`` or
``OverflowError``. The other chunks are read.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import pytest

from pickeval.logs.reader import open_log
from tests.logs.hostile import mcap_chunks, put, write_chunked_mcap
from tests.support.logs import ATTEMPT

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.logs.raw import ReadLoss

HUGE = [64 * 10**9, 10**12, 2**63, 2**64 - 1]


def _read(path: Path) -> tuple[list[int], list[ReadLoss]]:
    with open_log(path) as src:
        ids = [m.message.attempt_id for m in src.messages()]
        return ids, list(src.losses)


def _kept(times: list[int], start_ns: int, end_ns: int) -> list[int]:
    return [i for i, t in enumerate(times) if not start_ns <= t <= end_ns]


@pytest.mark.parametrize("length", HUGE)
def test_huge_chunk_record_length_with_an_index_loses_that_chunk(tmp_path: Path, length: int) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap")
    bad = mcap_chunks(log.path)[5]
    put(log.path, bad.length_at, "<Q", length)
    ids, losses = _read(log.path)
    (loss,) = [loss for loss in losses if loss.kind == "unreadable_chunk"]
    assert loss.offset == bad.offset
    assert f"record of {length} bytes at byte {bad.offset}" in loss.reason
    assert ids == _kept(log.times[ATTEMPT], bad.start_ns, bad.end_ns)


@pytest.mark.parametrize("length", HUGE)
def test_huge_record_length_without_an_index_is_a_truncation_at_its_offset(
    tmp_path: Path, length: int
) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap")
    bad = mcap_chunks(log.path)[5]
    put(log.path, bad.length_at, "<Q", length)
    log.path.write_bytes(log.path.read_bytes()[:-1])  # no end magic: the records are walked
    ids, losses = _read(log.path)
    (loss,) = [loss for loss in losses if loss.kind == "truncated"]
    assert loss.offset == bad.offset
    assert f"file ends inside the chunk record at byte {bad.offset}" in loss.reason
    # The chunks before it are kept, and the records of the chunk that claims the rest of the file.
    assert ids == [i for i, t in enumerate(log.times[ATTEMPT]) if t <= bad.end_ns]


@pytest.mark.parametrize("field", ["uncompressed_size", "data_length"])
@pytest.mark.parametrize("length", HUGE)
def test_huge_size_inside_a_chunk_loses_that_chunk(tmp_path: Path, field: str, length: int) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap")
    bad = mcap_chunks(log.path)[7]
    put(log.path, getattr(bad, f"{field}_at"), "<Q", length)
    ids, losses = _read(log.path)
    (loss,) = [loss for loss in losses if loss.kind == "unreadable_chunk"]
    assert loss.offset == bad.offset
    assert loss.reason.startswith(f"chunk at byte {bad.offset} declares {length} ")
    assert loss.messages_lost == len(log.times[ATTEMPT]) - len(ids)
    assert ids == _kept(log.times[ATTEMPT], bad.start_ns, bad.end_ns)


@pytest.mark.parametrize("length", HUGE)
def test_huge_message_length_inside_a_chunk_loses_that_chunk(tmp_path: Path, length: int) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap", compression="")
    bad = mcap_chunks(log.path)[3]
    assert log.path.read_bytes()[bad.data_at] == 0x05  # the chunk's records start with a message
    put(log.path, bad.data_at + 1, "<Q", length)
    put(log.path, bad.crc_at, "<I", 0)
    ids, losses = _read(log.path)
    (loss,) = [loss for loss in losses if loss.kind == "unreadable_chunk"]
    assert loss.offset == bad.offset
    assert f"the message record at byte 0 declares {length} bytes" in loss.reason
    assert ids == _kept(log.times[ATTEMPT], bad.start_ns, bad.end_ns)


def test_huge_schema_data_length_in_the_summary_falls_back_to_walking_the_records(tmp_path: Path) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap")
    data = log.path.read_bytes()
    (summary_start,) = struct.unpack_from("<Q", data, len(data) - 8 - 20)
    assert data[summary_start] == 0x03  # the summary starts with the schema record
    (name_length,) = struct.unpack_from("<I", data, summary_start + 11)
    at = summary_start + 15 + name_length
    (encoding_length,) = struct.unpack_from("<I", data, at)
    put(log.path, at + 4 + encoding_length, "<I", 2**32 - 1)  # the schema's data length
    ids, losses = _read(log.path)
    assert ids == list(range(len(log.times[ATTEMPT])))
    (loss,) = losses
    assert loss.kind == "metadata"
    assert "summary section cannot be used (a field declares 4294967295 bytes" in loss.reason


@pytest.mark.parametrize("offset", [2**40, 2**63 + 5])
def test_chunk_index_pointing_past_the_file_loses_that_chunk(tmp_path: Path, offset: int) -> None:
    log = write_chunked_mcap(tmp_path / "cell.mcap")
    data = log.path.read_bytes()
    target = mcap_chunks(log.path)[2]
    needle = struct.pack("<Q", target.offset)
    at = data.rindex(needle)  # the chunk index's chunk_start_offset, in the summary
    put(log.path, at, "<Q", min(offset, 2**64 - 1))
    ids, losses = _read(log.path)
    (loss,) = [loss for loss in losses if loss.kind == "unreadable_chunk"]
    assert "past the end of the file" in loss.reason
    assert ids == _kept(log.times[ATTEMPT], target.start_ns, target.end_ns)
