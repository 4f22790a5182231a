"""Bounds on what a damaged or hostile log can make the readers allocate.

Two rules hold for every reader in :mod:`pickeval.logs`:

- a length read from a file is compared with the bytes that are left (in the file, or in the enclosing
  record) before anything is allocated or read; a longer one is a truncated or corrupt record;
- compressed bytes are inflated as a stream, never past a bound: the size the record itself declares,
  a ceiling (:data:`DEFAULT_MAX_CHUNK_BYTES` unless the caller passes ``max_chunk_bytes`` to
  :func:`pickeval.logs.reader.open_log`) and :data:`MAX_INFLATION_RATIO` times the compressed size
  (beyond :data:`RATIO_FREE_BYTES`): `inflation_bound`. A chunk that inflates, or declares it
  inflates, beyond it is recorded as a loss, so a few kilobytes of zstd cannot take a gigabyte of
  memory or minutes of CPU.
"""

from __future__ import annotations

import bz2
from typing import TYPE_CHECKING, BinaryIO

import lz4.frame
import zstandard

from pickeval.logs.raw import CorruptRecord

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

DEFAULT_MAX_CHUNK_BYTES = 1 << 30
"""The most bytes one chunk (MCAP or ROS 1) or one compressed message may inflate to: 1 GiB.

Recorders write chunks of a few MiB; a chunk declaring more than this is refused (recorded as a loss)
without being inflated. Pass ``max_chunk_bytes`` to ``open_log`` to allow larger chunks.
"""

MAX_INFLATION_RATIO = 1024
"""The most bytes one compressed byte may inflate to, beyond the first :data:`RATIO_FREE_BYTES`.

A recorder's chunks inflate 1.5 to 8 times (the simulated cell's images); zstd and bz2 reach 30,000
times and more on runs of one byte, which is what a bomb is made of: 32 kB of zstd declaring 1 GiB
(890 kB of MCAP took 440 s and 2.2 GB before this bound; now it is refused before it is inflated).
"""
RATIO_FREE_BYTES = 64 << 20
"""What any compressed bytes may inflate to whatever their ratio (within the ceiling): a chunk of a
recorder's size, even of blank images, is never refused for compressing too well."""

_PIECE = 1 << 20  # inflate in 1 MiB pieces: memory follows what the data holds, not what it claims
# The first piece asks for the whole bound at once (up to this size): a recorder's chunk of a few MiB
# then inflates in one call into one buffer, with no pieces to join (on the simulated cell's zstd
# chunks: 0.85 s in 1 MiB pieces, 0.50 s in one, per 207 MB of chunks). The part of the buffer that
# nothing was written to is cut off before it is returned, so memory still follows the data.
_FIRST_PIECE = 64 << 20
_COMPRESSIONS = ("", "none", "zstd", "lz4", "bz2")


class InflateLimitError(CorruptRecord):
    """Compressed bytes inflate to more than the bound they were given."""

    def __init__(self, limit: int) -> None:
        super().__init__(f"inflates beyond {limit} bytes")
        self.limit = limit


def supported(compression: str) -> bool:
    return compression in _COMPRESSIONS


def inflation_bound(compressed: int, compression: str, *, limit: int) -> int:
    """The most bytes ``compressed`` bytes of ``compression`` may inflate to: ``limit`` (a ceiling, or
    the size a record declares), and no more than `MAX_INFLATION_RATIO` times ``compressed`` beyond
    `RATIO_FREE_BYTES`. Stored bytes (``none``) are bounded by ``limit`` alone."""
    if compression in ("", "none"):
        return limit
    return min(limit, max(RATIO_FREE_BYTES, MAX_INFLATION_RATIO * compressed))


def declared_refusal(declared: int, compressed: int, compression: str, *, limit: int) -> str | None:
    """Why a record declaring ``declared`` inflated bytes from ``compressed`` ones of ``compression``
    is not inflated at all (more than the ceiling ``limit``, or than `inflation_bound`), or None."""
    if declared > limit:
        return (
            f"declares {declared} uncompressed bytes, more than the ceiling of {limit} bytes "
            "(max_chunk_bytes); it was not inflated"
        )
    if declared > inflation_bound(compressed, compression, limit=limit):
        return (
            f"declares {declared} uncompressed bytes from {compressed} compressed ones, more than "
            f"{MAX_INFLATION_RATIO} times as many (the most any compressed bytes may inflate to beyond "
            f"{RATIO_FREE_BYTES} bytes); it was not inflated"
        )
    return None


def inflate(data: bytes | memoryview, compression: str, *, limit: int) -> bytes:
    """``data`` decompressed, at most ``limit`` bytes of it and never more than `inflation_bound`.

    Raises :class:`InflateLimitError` as soon as more than that comes out, and
    :class:`CorruptRecord` when the bytes do not decompress. A frame whose end is missing gives what
    decompresses of it (the records before a cut survive).
    """
    if compression in ("", "none"):
        if len(data) > limit:
            raise InflateLimitError(limit)
        return bytes(data)
    limit = inflation_bound(len(data), compression, limit=limit)
    pieces: list[bytes] = []
    total = 0
    try:
        for piece in _pieces(data, compression, first=min(limit + 1, _FIRST_PIECE)):
            total += len(piece)
            if total > limit:
                raise InflateLimitError(limit)
            pieces.append(piece)
    except (zstandard.ZstdError, RuntimeError, OSError, EOFError, ValueError) as err:
        if isinstance(err, CorruptRecord):
            raise
        raise CorruptRecord(f"{compression} data does not decompress: {err or type(err).__name__}") from err
    return pieces[0] if len(pieces) == 1 else b"".join(pieces)


def _pieces(data: bytes | memoryview, compression: str, *, first: int) -> Iterator[bytes]:
    """The inflated bytes in pieces: ``first`` bytes at most, then at most ``_PIECE`` at a time."""
    if compression == "zstd":
        # The bytes themselves, not a BytesIO over them: from a file object the reader takes its input
        # in 128 KiB reads, each copied (1.0 s against 0.85 s for the chunks above, in 1 MiB pieces).
        reader = zstandard.ZstdDecompressor().stream_reader(data, read_across_frames=True)
        size = first
        while piece := reader.read(size):
            yield piece
            size = _PIECE
    elif compression == "lz4":
        # LZ4FrameDecompressor and BZ2Decompressor hand out at most max_length bytes per call and keep
        # the rest of their input for the next one.
        lz4_state = lz4.frame.LZ4FrameDecompressor()
        piece = lz4_state.decompress(data, max_length=first)
        while piece:
            yield piece
            if lz4_state.eof or lz4_state.needs_input:
                return
            piece = lz4_state.decompress(b"", max_length=_PIECE)
    elif compression == "bz2":
        bz2_state = bz2.BZ2Decompressor()
        piece = bz2_state.decompress(data, max_length=_PIECE)
        while piece:
            yield piece
            if bz2_state.eof or bz2_state.needs_input:
                return
            piece = bz2_state.decompress(b"", max_length=_PIECE)
    else:
        raise CorruptRecord(f"compression {compression!r} is not supported ({', '.join(_COMPRESSIONS[2:])})")


def bounded_decompressor(compression: str, *, limit: int) -> Callable[[bytes], bytes]:
    """A one-argument decompressor for readers that take one (rosbags' ROS 1 chunks), bounded by ``limit``."""

    def decompress(data: bytes) -> bytes:
        return inflate(data, compression, limit=limit)

    return decompress


def read_at_most(f: BinaryIO, size: int, left: int) -> bytes:
    """``f.read(size)``, but never asking for more than the ``left`` bytes the file still holds.

    ``read(n)`` allocates ``n`` bytes before reading, so a length field of 2^63 must not reach it.
    """
    return f.read(max(0, min(size, left)))
