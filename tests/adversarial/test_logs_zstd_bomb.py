"""Threat: a decompression bomb: an MCAP chunk of a few kilobytes whose zstd or lz4 frame inflates to
far more than the chunk declares, or than any recorder writes (a gigabyte from kilobytes).

Guaranteed: chunks are inflated as a stream, never past the size the chunk declares nor past the
ceiling (``open_log(path, max_chunk_bytes=...)``, 1 GiB by default: `DEFAULT_MAX_CHUNK_BYTES`). A chunk
declaring more than the ceiling is not inflated at all. Either way the chunk is one ``unreadable_chunk``
ReadLoss whose reason says what it declares and that it inflates beyond, with its byte offset; memory
stays within a small multiple of the ceiling, and the other chunks are read. Here the ceiling is 8 MiB
and the bombs inflate to 64 MiB, so the test runs in a second.
"""

from __future__ import annotations

import tracemalloc
from typing import TYPE_CHECKING

import lz4.frame
import pytest
import zstandard

from pickeval.logs.bounds import DEFAULT_MAX_CHUNK_BYTES
from pickeval.logs.reader import open_log
from tests.logs.hostile import mcap_chunks, put, replace_chunk_data, write_chunked_mcap
from tests.support.logs import ATTEMPT

if TYPE_CHECKING:
    from pathlib import Path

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
