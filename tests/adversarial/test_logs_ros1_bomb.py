"""Threat: a ROS 1 bag whose compressed chunk (lz4 or bz2) inflates to far more than it declares, or
than any recorder writes; read through rosbags (an intact bag) or through the scanner (a damaged one).

Guaranteed: both readers inflate a chunk as a stream, never past the ceiling
(``open_log(path, max_chunk_bytes=...)``) nor, in the scanner, past the size the chunk declares. The
chunk is a loss whose reason says what it declares and that it inflates beyond; memory stays within a
small multiple of the ceiling. Here the ceiling is 1 MiB and the bomb inflates to 32 MiB of zeros.
"""

from __future__ import annotations

import struct
import tracemalloc
from typing import TYPE_CHECKING, cast

import pytest
from rosbags.rosbag1 import Writer as Ros1Writer

from pickeval.logs.reader import open_log
from pickeval.logs.ros1_stream import Ros1ScanPart
from pickeval.schemas.typestore import ros1_typestore
from tests.support.logs import ATTEMPT, IMAGE, START_NS, make_attempt

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.logs.raw import ReadLoss

CEILING = 1 << 20
BOMB = 32 << 20


def _bag_with_a_bomb(path: Path, compression: str) -> Path:
    """Attempts in small chunks around one chunk holding a 32 MiB message of zeros."""
    store = ros1_typestore()
    writer = Ros1Writer(path)
    writer.chunk_threshold = 1  # one message per chunk
    writer.set_compression(Ros1Writer.CompressionFormat[compression.upper()])
    with writer:
        attempts = writer.add_connection(ATTEMPT, "pickeval_msgs/msg/PickAttempt", typestore=store)
        images = writer.add_connection(IMAGE, "std_msgs/msg/String", typestore=store)
        for i in range(4):
            ns = START_NS + i * 100_000_000
            message = make_attempt(store, i, ns, ros1=True)
            writer.write(attempts, ns, store.serialize_ros1(message, "pickeval_msgs/msg/PickAttempt"))
            if i == 1:
                zeros = struct.pack("<I", BOMB) + bytes(BOMB)  # a std_msgs/String of BOMB NULs
                writer.write(images, ns + 1, zeros)
    return path


def _peak_while(read: object) -> tuple[object, int]:
    tracemalloc.start()
    try:
        result = read()  # type: ignore[operator]
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return result, peak


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_an_intact_bag_stops_at_the_bomb_chunk_within_the_bound(tmp_path: Path, compression: str) -> None:
    bag = _bag_with_a_bomb(tmp_path / "cell.bag", compression)

    def read() -> tuple[list[int], list[str]]:
        with open_log(bag, max_chunk_bytes=CEILING) as src:
            ids = [m.message.attempt_id for m in src.messages([ATTEMPT, IMAGE]) if m.topic == ATTEMPT]
            return ids, [loss.reason for loss in src.losses if loss.kind == "unreadable_chunk"]

    result, peak = _peak_while(read)
    ids, reasons = cast("tuple[list[int], list[str]]", result)
    assert peak < 4 * CEILING  # the bomb's 32 MiB were never held
    assert ids == [0, 1]  # read up to the bomb, in time order
    (reason,) = reasons
    assert f"inflates beyond {CEILING} bytes" in reason


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_the_scanner_refuses_a_chunk_declaring_more_than_the_ceiling(
    tmp_path: Path, compression: str
) -> None:
    bag = _bag_with_a_bomb(tmp_path / "cell.bag", compression)

    part, peak = _peak_while(lambda: Ros1ScanPart(bag, CEILING))
    assert peak < 4 * CEILING
    assert isinstance(part, Ros1ScanPart)
    (loss,) = [loss for loss in part.losses if loss.kind == "unreadable_chunk"]
    assert f"more than the ceiling of {CEILING} bytes" in loss.reason
    later: list[ReadLoss] = []
    assert len(list(part.raw_messages([ATTEMPT], None, None, later))) == 4  # the other chunks are read


@pytest.mark.parametrize("compression", ["lz4", "bz2"])
def test_the_scanner_stops_a_chunk_inflating_beyond_what_it_declares(
    tmp_path: Path, compression: str
) -> None:
    bag = _bag_with_a_bomb(tmp_path / "cell.bag", compression)
    data = bytearray(bag.read_bytes())
    # The bomb chunk's header field size=<uint32> (the largest one): declare 1000 bytes instead.
    field = struct.pack("<I", 9) + b"size="
    starts = [i + len(field) for i in range(len(data)) if data.startswith(field, i)]
    declared_at = max(starts, key=lambda i: struct.unpack_from("<I", data, i)[0])
    assert struct.unpack_from("<I", data, declared_at)[0] > BOMB
    data[declared_at : declared_at + 4] = struct.pack("<I", 1000)
    bag.write_bytes(bytes(data))

    part, peak = _peak_while(lambda: Ros1ScanPart(bag, 64 * CEILING))
    assert peak < 4 * CEILING  # bounded by the 1000 bytes declared, not by the ceiling
    assert isinstance(part, Ros1ScanPart)
    (loss,) = [loss for loss in part.losses if loss.kind == "unreadable_chunk"]
    assert "declares 1000 uncompressed bytes but inflates beyond 1000 bytes" in loss.reason
