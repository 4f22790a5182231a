"""Reading a ``.safetensors`` file's header in pure Python, before any tensor (or network) is made.

The format: an 8-byte little-endian header length, that many bytes of JSON naming each tensor's
dtype, shape and byte range in the data that follows. Reading the header alone tells what loading
the file would build, so a checkpoint can be compared with the network its config describes (and
refused) before memory is spent on either. The length is bounded (as the safetensors library bounds
it), the JSON must be an object of tensors whose byte ranges lie in the file and match their shape
and dtype; a damaged file is a `ModelError` naming it, never the library's own exception.
"""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING, Any

from pickeval.errors import ModelError

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["DTYPE_BYTES", "MAX_HEADER_BYTES", "TensorInfo", "read_safetensors_header"]

MAX_HEADER_BYTES = 100_000_000  # the safetensors library's own bound
DTYPE_BYTES = {
    "BOOL": 1,
    "U8": 1,
    "I8": 1,
    "F8_E5M2": 1,
    "F8_E4M3": 1,
    "I16": 2,
    "U16": 2,
    "F16": 2,
    "BF16": 2,
    "I32": 4,
    "U32": 4,
    "F32": 4,
    "I64": 8,
    "U64": 8,
    "F64": 8,
}

TensorInfo = tuple[str, tuple[int, ...]]
"""A tensor's dtype (safetensors' name) and shape."""


class _Damaged(ModelError):
    """One problem of the header, said in words; becomes the `ModelError` naming the file."""


def _tensor(name: str, entry: Any, data_bytes: int) -> TensorInfo:
    if not isinstance(entry, dict):
        msg = f"tensor {name!r} is not described by an object"
        raise _Damaged(msg)
    dtype, shape, offsets = entry.get("dtype"), entry.get("shape"), entry.get("data_offsets")
    if dtype not in DTYPE_BYTES:
        msg = f"tensor {name!r} has dtype {dtype!r}"
        raise _Damaged(msg)
    if not isinstance(shape, list) or not all(
        isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in shape
    ):
        msg = f"tensor {name!r} has no valid shape"
        raise _Damaged(msg)
    if (
        not isinstance(offsets, list)
        or len(offsets) != 2
        or not all(isinstance(o, int) and not isinstance(o, bool) for o in offsets)
        or not 0 <= offsets[0] <= offsets[1] <= data_bytes
    ):
        msg = f"tensor {name!r} has byte range {offsets!r}, outside the file's {data_bytes} data bytes"
        raise _Damaged(msg)
    if offsets[1] - offsets[0] != math.prod(shape) * DTYPE_BYTES[dtype]:
        msg = f"tensor {name!r} of shape {shape} {dtype} does not fill its byte range {offsets}"
        raise _Damaged(msg)
    return dtype, tuple(shape)


def read_safetensors_header(path: Path, *, fix: str) -> dict[str, TensorInfo]:
    """Tensor name -> (dtype, shape) from the header of ``path``, checked against the file's size;
    `ModelError` naming ``path`` and ``fix`` when it is not a sound safetensors file."""
    try:
        size = path.stat().st_size
        with path.open("rb") as handle:
            prefix = handle.read(8)
            if len(prefix) < 8:
                msg = f"{size} bytes, shorter than the header length"
                raise _Damaged(msg)
            length = int.from_bytes(prefix, "little")
            if length > min(MAX_HEADER_BYTES, size - 8):
                msg = f"header length {length} exceeds the file ({size} bytes) or {MAX_HEADER_BYTES} bytes"
                raise _Damaged(msg)
            header = json.loads(handle.read(length))
        if not isinstance(header, dict):
            msg = "the header is not a JSON object"
            raise _Damaged(msg)
        data_bytes = size - 8 - length
        tensors = {
            str(name): _tensor(str(name), entry, data_bytes)
            for name, entry in header.items()
            if name != "__metadata__"
        }
    except OSError as err:
        msg = f"{path}: cannot be read ({err.strerror or err}); {fix}"
        raise ModelError(msg) from err
    except RecursionError as err:
        msg = f"{path}: not a sound safetensors file (its header is nested too deep); {fix}"
        raise ModelError(msg) from err
    except (_Damaged, ValueError) as err:  # UnicodeDecodeError and JSONDecodeError are ValueErrors
        msg = f"{path}: not a sound safetensors file ({err}); {fix}"
        raise ModelError(msg) from err
    return tensors
