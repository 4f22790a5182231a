"""Lossless encoding of image arrays stored as blobs in the lake.

A blob is ``magic (4 bytes) | dtype (1) | channels (1) | height (u16) | width (u16) | payload``; the
magic names the codec, so every blob says how to read it and blobs of different codecs mix freely.

- ``zstd1``: zstd level 1 on the raw array. Its entropy coder is what shrinks noisy colour images
  (about 1.4x on the synthetic cell); instance masks shrink about 150x.
- ``lz4``: an LZ4 block on the raw array. It finds repeats only (no entropy coding): colour images
  stay their size, depth shrinks about 2x, and it encodes depth about 1.6x and decodes 2x faster than
  zstd1.
- ``png``: PNG level 1, for interchange; about 9x slower to encode than zstd1.

Measured numbers per modality are printed by ``bench/ingest_throughput.py``. None of the codecs
carries a checksum: a cut or garbled payload raises `ImageCodecError`, a flipped bit inside a literal
run does not (Parquet page checksums are the place for that).
"""

from __future__ import annotations

import struct
import threading

import cv2
import lz4.block
import numpy as np
import zstandard

from pickeval.errors import ConfigError, DecodeError

_HEADER = struct.Struct("<4sBBHH")
_DTYPES: dict[int, np.dtype] = {1: np.dtype(np.uint8), 2: np.dtype(np.uint16), 3: np.dtype(np.float32)}
_DTYPE_CODES = {v: k for k, v in _DTYPES.items()}
CODECS = ("zstd1", "lz4", "png")
DEFAULT_CODEC = "zstd1"

# The 4-byte magic holds a codec name cut to 4 characters ("zstd1" is stored as "zstd").
_MAGIC = {name: name.encode().ljust(4, b"\0")[:4] for name in CODECS}
_CODEC_OF_MAGIC = {magic: name for name, magic in _MAGIC.items()}

# zstandard's (de)compressor objects must not be shared by threads at once: one per thread.
_codec_state = threading.local()


def _zstd_compressor() -> zstandard.ZstdCompressor:
    compressor: zstandard.ZstdCompressor | None = getattr(_codec_state, "compressor", None)
    if compressor is None:
        compressor = _codec_state.compressor = zstandard.ZstdCompressor(level=1)
    return compressor


def _zstd_decompressor() -> zstandard.ZstdDecompressor:
    decompressor: zstandard.ZstdDecompressor | None = getattr(_codec_state, "decompressor", None)
    if decompressor is None:
        decompressor = _codec_state.decompressor = zstandard.ZstdDecompressor()
    return decompressor


class ImageCodecError(DecodeError):
    """A blob could not be decoded."""


def encode_image(array: np.ndarray, *, codec: str = DEFAULT_CODEC) -> bytes:
    """Encode a 2-D or HxWxC array of uint8, uint16 or float32 losslessly."""
    if array.ndim not in (2, 3):
        msg = f"image must be HxW or HxWxC, got shape {array.shape}"
        raise DecodeError(msg)
    dtype = array.dtype
    if dtype not in _DTYPE_CODES:
        msg = f"image dtype must be uint8, uint16 or float32, got {dtype}"
        raise DecodeError(msg)
    if codec not in _MAGIC:
        msg = f"unknown image codec {codec!r}; codecs: {', '.join(CODECS)}"
        raise ConfigError(msg)
    height, width = array.shape[:2]
    channels = 1 if array.ndim == 2 else array.shape[2]
    header = _HEADER.pack(_MAGIC[codec], _DTYPE_CODES[dtype], channels, height, width)
    # Both compressors read the array's buffer in place: no copy of the pixels before compressing.
    data = np.ascontiguousarray(array)
    compressed: bytes
    if codec == "zstd1":
        compressed = _zstd_compressor().compress(data.data)
        return header + compressed
    if codec == "lz4":
        # The header already gives the decoded size, so the block does not store it again.
        compressed = lz4.block.compress(data.data, mode="default", store_size=False)
        return header + compressed
    if dtype == np.float32:
        msg = "png cannot hold float32 images; use codec 'zstd1' or 'lz4'"
        raise ConfigError(msg)
    if channels == 3:
        data = cv2.cvtColor(data, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", data, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        msg = "png encoding failed"
        raise ImageCodecError(msg)
    return header + buf.tobytes()


def blob_codec(blob: bytes) -> str:
    """The codec a blob was written with, from its magic; raises `ImageCodecError` if unknown."""
    magic = bytes(blob[:4])
    codec = _CODEC_OF_MAGIC.get(magic)
    if codec is None:
        msg = f"image blob has unknown codec magic {magic!r}; codecs: {', '.join(CODECS)}"
        raise ImageCodecError(msg)
    return codec


def decode_image(blob: bytes) -> np.ndarray:
    """Decode a blob written by :func:`encode_image`, whatever its codec; the result may be read-only."""
    if len(blob) < _HEADER.size:
        msg = f"image blob of {len(blob)} bytes is shorter than its {_HEADER.size}-byte header"
        raise ImageCodecError(msg)
    codec = blob_codec(blob)
    _, dtype_code, channels, height, width = _HEADER.unpack_from(blob)
    if dtype_code not in _DTYPES:
        msg = f"{codec} image blob has unknown dtype code {dtype_code}"
        raise ImageCodecError(msg)
    dtype = _DTYPES[dtype_code]
    shape = (height, width) if channels == 1 else (height, width, channels)
    size = height * width * channels * dtype.itemsize
    payload = memoryview(blob)[_HEADER.size :]
    if codec == "png":
        out = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_UNCHANGED)
        if out is None or out.size * out.itemsize != size:
            msg = (
                f"png payload of {len(payload)} bytes does not decode to a {width}x{height}x{channels} image"
            )
            raise ImageCodecError(msg)
        if channels == 3:
            out = cv2.cvtColor(out, cv2.COLOR_BGR2RGB)
        return out.reshape(shape)
    try:
        if codec == "zstd1":
            raw = _zstd_decompressor().decompress(payload, max_output_size=size)
        else:
            raw = lz4.block.decompress(payload, uncompressed_size=size)
    except (zstandard.ZstdError, lz4.block.LZ4BlockError) as err:
        msg = f"{codec} payload of {len(payload)} bytes is corrupt: {err}"
        raise ImageCodecError(msg) from err
    if len(raw) != size:
        msg = (
            f"{codec} payload decodes to {len(raw)} bytes; the header's {width}x{height}x{channels} "
            f"{dtype} image needs {size}"
        )
        raise ImageCodecError(msg)
    return np.frombuffer(raw, dtype=dtype).reshape(shape)


AUTO = "auto"
"""The scene-image codec choice per column (see `AUTO_CODECS`), for ingest."""

AUTO_CODECS: dict[str, str] = {"rgb": "zstd1", "depth": "lz4", "instances": "zstd1"}
"""Per column of ``scene_images``, the codec that costs ingest least (encoding plus writing the bytes)."""


def scene_codecs(codec: str) -> dict[str, str]:
    """Codec per ``scene_images`` column for an ingest setting: ``auto``, a codec name for all columns,
    or ``column=codec`` pairs (``rgb=zstd1,depth=lz4``; columns left out keep their `AUTO_CODECS` one).
    """
    if codec == AUTO:
        return dict(AUTO_CODECS)
    if "=" not in codec:
        _check_codec(codec)
        return dict.fromkeys(AUTO_CODECS, codec)
    out = dict(AUTO_CODECS)
    for pair in codec.split(","):
        column, _, name = pair.partition("=")
        if column.strip() not in AUTO_CODECS:
            msg = f"image codec setting {codec!r} names column {column!r}; columns: {', '.join(AUTO_CODECS)}"
            raise ConfigError(msg)
        out[column.strip()] = _check_codec(name.strip())
    return out


def _check_codec(name: str) -> str:
    if name not in _MAGIC:
        msg = f"unknown image codec {name!r}; codecs: {', '.join(CODECS)} (or {AUTO} for scene images)"
        raise ConfigError(msg)
    return name


def codecs_label(codecs: dict[str, str]) -> str:
    """The ``codec`` value of a ``scene_images`` row: one name, or ``column=codec`` pairs when mixed."""
    names = set(codecs.values())
    if len(names) == 1:
        return names.pop()
    return ",".join(f"{column}={name}" for column, name in codecs.items())
