"""Lossless encoding of image arrays stored as blobs in the lake.

A blob is ``magic (4 bytes) | dtype (1) | channels (1) | height (u16) | width (u16) | payload``.
``zstd1`` compresses the raw array with zstd level 1: on 612x512 scenes it encodes the three images of a
scene about 9x faster than PNG level 1 and decodes about 4x faster (see ``bench/ingest_throughput.py``);
``png`` is kept for interchange.
"""

from __future__ import annotations

import struct

import cv2
import numpy as np
import zstandard

_HEADER = struct.Struct("<4sBBHH")
_DTYPES: dict[int, np.dtype] = {1: np.dtype(np.uint8), 2: np.dtype(np.uint16), 3: np.dtype(np.float32)}
_DTYPE_CODES = {v: k for k, v in _DTYPES.items()}
CODECS = ("zstd1", "png")
DEFAULT_CODEC = "zstd1"

_CODEC_OF_MAGIC = {name.encode().ljust(4, b"\0")[:4]: name for name in CODECS}

_compressor = zstandard.ZstdCompressor(level=1)
_decompressor = zstandard.ZstdDecompressor()


class ImageCodecError(ValueError):
    """A blob could not be decoded."""


def encode_image(array: np.ndarray, *, codec: str = DEFAULT_CODEC) -> bytes:
    """Encode a 2-D or HxWxC array of uint8, uint16 or float32 losslessly."""
    if array.ndim not in (2, 3):
        msg = f"image must be HxW or HxWxC, got shape {array.shape}"
        raise ValueError(msg)
    dtype = array.dtype
    if dtype not in _DTYPE_CODES:
        msg = f"image dtype must be uint8, uint16 or float32, got {dtype}"
        raise ValueError(msg)
    height, width = array.shape[:2]
    channels = 1 if array.ndim == 2 else array.shape[2]
    header = _HEADER.pack(codec.encode().ljust(4, b"\0")[:4], _DTYPE_CODES[dtype], channels, height, width)
    data = np.ascontiguousarray(array)
    if codec == "zstd1":
        return header + _compressor.compress(data.tobytes())
    if codec == "png":
        if dtype == np.float32:
            msg = "png cannot hold float32 images; use codec 'zstd1'"
            raise ValueError(msg)
        if channels == 3:
            data = cv2.cvtColor(data, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(".png", data, [cv2.IMWRITE_PNG_COMPRESSION, 1])
        if not ok:
            msg = "png encoding failed"
            raise ImageCodecError(msg)
        return header + buf.tobytes()
    msg = f"unknown image codec {codec!r}; codecs: {', '.join(CODECS)}"
    raise ValueError(msg)


def decode_image(blob: bytes) -> np.ndarray:
    """Decode a blob written by :func:`encode_image`."""
    if len(blob) < _HEADER.size:
        msg = f"image blob of {len(blob)} bytes is shorter than its header"
        raise ImageCodecError(msg)
    magic, dtype_code, channels, height, width = _HEADER.unpack_from(blob)
    # The 4-byte magic holds a codec name cut to 4 characters ("zstd1" is stored as "zstd").
    codec = _CODEC_OF_MAGIC.get(magic, magic.rstrip(b"\0").decode())
    if dtype_code not in _DTYPES:
        msg = f"image blob has unknown dtype code {dtype_code}"
        raise ImageCodecError(msg)
    dtype = _DTYPES[dtype_code]
    shape = (height, width) if channels == 1 else (height, width, channels)
    payload = memoryview(blob)[_HEADER.size :]
    if codec == "zstd1":
        raw = _decompressor.decompress(payload, max_output_size=height * width * channels * dtype.itemsize)
        return np.frombuffer(raw, dtype=dtype).reshape(shape)
    if codec == "png":
        out = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_UNCHANGED)
        if out is None:
            msg = "png payload could not be decoded"
            raise ImageCodecError(msg)
        if channels == 3:
            out = cv2.cvtColor(out, cv2.COLOR_BGR2RGB)
        return out.reshape(shape)
    msg = f"image blob has unknown codec {codec!r}"
    raise ImageCodecError(msg)
