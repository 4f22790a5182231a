"""Threat: a decompression bomb: an MCAP chunk of a few kilobytes whose zstd or lz4 frame inflates to
far more than the chunk declares, or than any recorder writes (a gigabyte from kilobytes).

Guaranteed: chunks are inflated as a stream, never past the size the chunk declares nor past the
ceiling (``open_log(path, max_chunk_bytes=...)``, 1 GiB by default: `DEFAULT_MAX_CHUNK_BYTES`) nor
past `MAX_INFLATION_RATIO` (1024) times its compressed size beyond 64 MiB. A chunk declaring more
than the ceiling or than the ratio allows is not inflated at all. Either way the chunk is one
``unreadable_chunk`` ReadLoss whose reason says what it declares and that it inflates beyond, with
its byte offset; memory stays within a small multiple of the ceiling, and the other chunks are read.
Here the ceiling is 8 MiB and the bombs inflate to 64 MiB, so the test runs in a second; the last
test reads the bomb that took 440 s and 2.2 GB (an 890 kB file whose 32 kB zstd frame declares and
holds 1 GiB) with the default ceiling, in a child process whose peak RSS it bounds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tracemalloc
from typing import TYPE_CHECKING, Any

import lz4.frame
import pytest
import zstandard

from pickeval.logs.bounds import (
    DEFAULT_MAX_CHUNK_BYTES,
    MAX_INFLATION_RATIO,
    RATIO_FREE_BYTES,
    InflateLimitError,
    inflate,
)
from pickeval.logs.reader import open_log
from tests.logs.hostile import mcap_chunks, put, replace_chunk_data, write_chunked_mcap
from tests.support.logs import ATTEMPT

if TYPE_CHECKING:
    from pathlib import Path

    from tests.logs.hostile import ChunkAt

CEILING = 8 << 20
BOMB = 64 << 20


def _bomb(compression: str, *, content_size: bool = True) -> bytes:
    zeros = bytes(BOMB)
    if compression == "lz4":
        return bytes(lz4.frame.compress(zeros))
    return zstandard.ZstdCompressor(write_content_size=content_size).compress(zeros)


@pytest.mark.parametrize(
    ("compression", "content_size", "declared", "says"),
    [
        ("zstd", True, BOMB, "more than the ceiling of 8388608 bytes"),
        ("zstd", True, 2**63, "more than the ceiling of 8388608 bytes"),
        ("zstd", True, None, "uncompressed bytes but inflates beyond that"),
        ("zstd", False, None, "uncompressed bytes but inflates beyond that"),
        ("zstd", False, CEILING, "declares 8388608 uncompressed bytes but inflates beyond that"),
        ("lz4", True, None, "uncompressed bytes but inflates beyond that"),
        ("lz4", True, BOMB, "more than the ceiling of 8388608 bytes"),
    ],
)
def test_bomb_chunk_is_refused_within_the_bound(
    tmp_path: Path, compression: str, content_size: bool, declared: int | None, says: str
) -> None:
    # Chunks of incompressible blobs, each large enough to hold the bomb frame in place.
    log = write_chunked_mcap(
        tmp_path / "cell.mcap", attempts=12, chunk_size=40_000, blob_bytes=300_000, compression=compression
    )
    chunks = mcap_chunks(log.path)
    bomb = chunks[len(chunks) // 2]
    replace_chunk_data(log.path, bomb, _bomb(compression, content_size=content_size))
    put(log.path, bomb.crc_at, "<I", 0)
    if declared is not None:
        put(log.path, bomb.uncompressed_size_at, "<Q", declared)

    tracemalloc.start()
    try:
        with open_log(log.path, max_chunk_bytes=CEILING) as src:
            attempts = [m.message.attempt_id for m in src.messages([ATTEMPT])]
            losses = list(src.losses)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()

    assert peak < 4 * CEILING  # the bomb's 64 MiB were never held
    (loss,) = [loss for loss in losses if loss.kind == "unreadable_chunk"]
    assert loss.offset == bomb.offset
    assert loss.reason.startswith(f"chunk at byte {bomb.offset} declares ")
    assert says in loss.reason
    assert loss.messages_lost == 2  # an attempt and a blob
    lost = [i for i, t in enumerate(log.times[ATTEMPT]) if bomb.start_ns <= t <= bomb.end_ns]
    assert attempts == [i for i in range(12) if i not in lost]


def test_the_default_ceiling_is_one_gibibyte() -> None:
    assert DEFAULT_MAX_CHUNK_BYTES == 1 << 30


def test_the_ratio_bounds_inflation_beyond_its_free_bytes() -> None:
    zeros = zstandard.ZstdCompressor(write_content_size=False).compress(bytes(RATIO_FREE_BYTES + (1 << 20)))
    assert len(zeros) * MAX_INFLATION_RATIO < RATIO_FREE_BYTES  # zeros compress far more than 1024 times
    with pytest.raises(InflateLimitError, match=f"inflates beyond {RATIO_FREE_BYTES} bytes"):
        inflate(zeros, "zstd", limit=DEFAULT_MAX_CHUNK_BYTES)
    blank = zstandard.ZstdCompressor().compress(bytes(RATIO_FREE_BYTES))  # a chunk of blank images
    assert len(inflate(blank, "zstd", limit=DEFAULT_MAX_CHUNK_BYTES)) == RATIO_FREE_BYTES


def _gibibyte_frame() -> bytes:
    """1 GiB of zeros as one zstd frame that declares it: 32,790 bytes, compressed as a stream."""
    compressor = zstandard.ZstdCompressor(level=3).compressobj(size=1 << 30)
    piece = bytes(1 << 20)
    return b"".join([*(compressor.compress(piece) for _ in range(1024)), compressor.flush()])


def gibibyte_bomb_mcap(path: Path) -> tuple[Path, ChunkAt]:
    """An 890 kB MCAP whose middle chunk is replaced by a 32 kB zstd frame of 1 GiB that it declares
    (its CRC unset): the first round's F9 file."""
    log = write_chunked_mcap(path, attempts=22, chunk_size=40_000, blob_bytes=40_000, compression="zstd")
    chunks = mcap_chunks(log.path)
    bomb = chunks[len(chunks) // 2]
    replace_chunk_data(log.path, bomb, _gibibyte_frame())
    put(log.path, bomb.crc_at, "<I", 0)
    put(log.path, bomb.uncompressed_size_at, "<Q", 1 << 30)
    return log.path, bomb


_CHILD = """
import json, resource, sys
from pickeval.logs.reader import open_log
with open_log(sys.argv[1]) as src:
    n = sum(1 for _ in src.messages())
    losses = [loss.reason for loss in src.losses if loss.kind == "unreadable_chunk"]
rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"messages": n, "losses": losses, "rss": rss}))
"""


def _read_in_child(path: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        check=True,
    )
    answer: dict[str, Any] = json.loads(done.stdout)
    return answer


def test_a_frame_declaring_a_gibibyte_is_refused_in_little_memory(tmp_path: Path) -> None:
    intact = write_chunked_mcap(
        tmp_path / "intact.mcap", attempts=22, chunk_size=40_000, blob_bytes=40_000, compression="zstd"
    )
    path, bomb = gibibyte_bomb_mcap(tmp_path / "bomb.mcap")
    assert 850_000 < path.stat().st_size < 950_000
    baseline, read = _read_in_child(intact.path), _read_in_child(path)
    assert baseline["messages"] == 44 and baseline["losses"] == []
    assert read["messages"] == 42  # the bomb's chunk held an attempt and a blob
    (reason,) = read["losses"]
    assert reason.startswith(f"chunk at byte {bomb.offset} declares 1073741824 uncompressed bytes from ")
    assert "more than 1024 times as many" in reason and reason.endswith("it was not inflated")
    # ru_maxrss is in KiB: the bomb costs less than 32 MiB above reading the intact file
    assert read["rss"] - baseline["rss"] < 32 << 10


def test_a_chunk_of_zeros_ends_at_its_first_record(tmp_path: Path) -> None:
    # Zeros that inflate to exactly what the chunk declares: each 9 of them an empty record of opcode
    # 0, which MCAP reserves as invalid (64 MiB of them took 72 s to walk).
    log = write_chunked_mcap(
        tmp_path / "cell.mcap", attempts=12, chunk_size=40_000, blob_bytes=300_000, compression="zstd"
    )
    chunks = mcap_chunks(log.path)
    zeros = chunks[len(chunks) // 2]
    replace_chunk_data(log.path, zeros, zstandard.ZstdCompressor().compress(bytes(CEILING)))
    put(log.path, zeros.crc_at, "<I", 0)
    put(log.path, zeros.uncompressed_size_at, "<Q", CEILING)
    with open_log(log.path, max_chunk_bytes=CEILING) as src:
        assert sum(1 for _ in src.messages([ATTEMPT])) == 11
        (loss,) = [loss for loss in src.losses if loss.kind == "unreadable_chunk"]
    assert (
        loss.reason
        == f"chunk at byte {zeros.offset}: the record at byte 0 of its records has opcode 0x00 (invalid)"
    )
