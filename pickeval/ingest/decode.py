"""Messages of the log contract -> numpy arrays and plain row values.

Images arrive as rosbags dataclasses (``sensor_msgs/msg/Image`` or ``CompressedImage``) or, from JSON
MCAP channels, as dicts; both are read through :func:`field`. Every decoder returns the lake's
canonical form: colour HxWx3 uint8 in RGB order, depth HxW uint16 millimetres (0 = invalid), instance
ids HxW uint16 (0 = background). A message that cannot be decoded raises `DecodeError`, whose text is
the quarantine reason.
"""

from __future__ import annotations

import base64
from typing import Any

import cv2
import numpy as np

from pickeval.errors import DecodeError
from pickeval.ingest.topic_map import COMPRESSED_ENCODINGS
from pickeval.schemas.camera import Intrinsics

_MAX_UINT16 = 65535


def field(message: Any, name: str) -> Any:
    """Field ``name`` of a deserialised message (dataclass) or of a JSON message (dict)."""
    if isinstance(message, dict):
        try:
            return message[name]
        except KeyError as err:
            msg = f"message has no field {name!r}"
            raise DecodeError(msg) from err
    try:
        return getattr(message, name)
    except AttributeError as err:
        msg = f"message of type {type(message).__name__} has no field {name!r}"
        raise DecodeError(msg) from err


def stamp_ns(time: Any) -> int:
    """Nanoseconds of a ``builtin_interfaces/Time`` (ROS 1 times are read into the same shape)."""
    return int(field(time, "sec")) * 1_000_000_000 + int(field(time, "nanosec"))


def header_stamp_ns(message: Any) -> int:
    return stamp_ns(field(field(message, "header"), "stamp"))


def _bytes(data: Any) -> np.ndarray:
    """The ``data`` field as a flat uint8 array, without copying where possible."""
    if isinstance(data, np.ndarray):
        return data.view(np.uint8).reshape(-1)
    if isinstance(data, str):  # JSON MCAP encodes byte arrays as base64
        return np.frombuffer(base64.b64decode(data), np.uint8)
    if isinstance(data, bytes | bytearray | memoryview):
        return np.frombuffer(data, np.uint8)
    return np.asarray(data, dtype=np.uint8).reshape(-1)


_RAW_LAYOUT: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "16UC1": (np.dtype(np.uint16), 1),
    "mono16": (np.dtype(np.uint16), 1),
    "32FC1": (np.dtype(np.float32), 1),
    "32SC1": (np.dtype(np.int32), 1),
}


def raw_image(message: Any, *, expect: str) -> np.ndarray:
    """The pixels of a ``sensor_msgs/Image`` whose encoding must be ``expect``, as an HxW[xC] array.

    Row padding (``step`` larger than a row) and big-endian data are handled; the result may be a
    read-only view on the message buffer.
    """
    encoding = str(field(message, "encoding"))
    if encoding != expect:
        msg = f"image encoding {encoding!r}, the topic map expects {expect!r}; fix the role's encoding"
        raise DecodeError(msg)
    dtype, channels = _RAW_LAYOUT[expect]
    height, width, step = (
        int(field(message, "height")),
        int(field(message, "width")),
        int(field(message, "step")),
    )
    row_bytes = width * channels * dtype.itemsize
    data = _bytes(field(message, "data"))
    if height <= 0 or width <= 0 or step < row_bytes or data.size < step * height:
        needs = row_bytes * height
        msg = f"image of {width}x{height} ({expect}, step {step}) holds {data.size} bytes, needs {needs}"
        raise DecodeError(msg)
    rows = data[: step * height].reshape(height, step)[:, :row_bytes]
    if field(message, "is_bigendian") and dtype.itemsize > 1:
        dtype = dtype.newbyteorder(">")
    pixels = np.ascontiguousarray(rows).view(dtype)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape)


def compressed_image(message: Any, *, flags: int = cv2.IMREAD_UNCHANGED) -> np.ndarray:
    """Decode a ``sensor_msgs/CompressedImage`` (JPEG or PNG) with OpenCV; colour comes out BGR."""
    data = _bytes(field(message, "data"))
    out = cv2.imdecode(data, flags) if data.size else None
    if out is None:
        fmt = field(message, "format")
        msg = f"compressed image (format {fmt!r}, {data.size} bytes) could not be decoded"
        raise DecodeError(msg)
    return out


def decode_color(message: Any, encoding: str) -> np.ndarray:
    """Colour image -> HxWx3 uint8, RGB order."""
    if encoding in COMPRESSED_ENCODINGS:
        bgr = compressed_image(message, flags=cv2.IMREAD_COLOR)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    pixels = raw_image(message, expect=encoding)
    if encoding == "bgr8":
        return cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB)
    return pixels


def decode_depth(message: Any, encoding: str) -> np.ndarray:
    """Depth image -> HxW uint16 millimetres, 0 = invalid (NaN, inf, <= 0 or beyond 65.535 m)."""
    pixels = raw_image(message, expect=encoding)
    if encoding == "16UC1":
        return pixels.astype(np.uint16, copy=False)
    metres = pixels.astype(np.float32, copy=False)
    valid = np.isfinite(metres) & (metres > 0) & (metres * 1000.0 <= _MAX_UINT16)
    return np.where(valid, np.rint(metres * 1000.0), 0).astype(np.uint16)


def decode_instances(message: Any, encoding: str) -> np.ndarray:
    """Instance id image -> HxW uint16 (0 = background)."""
    pixels = raw_image(message, expect=encoding)
    if encoding == "16UC1":
        return pixels.astype(np.uint16, copy=False)
    low, high = int(pixels.min()), int(pixels.max())
    if low < 0 or high > _MAX_UINT16:
        msg = f"instance ids span {low}..{high}; the lake holds ids 0..{_MAX_UINT16}"
        raise DecodeError(msg)
    return pixels.astype(np.uint16)


def decode_image(role: str, message: Any, encoding: str) -> np.ndarray:
    """Dispatch on the image role (color, depth, instances)."""
    if role == "color":
        return decode_color(message, encoding)
    if role == "depth":
        return decode_depth(message, encoding)
    if role == "instances":
        return decode_instances(message, encoding)
    msg = f"role {role!r} is not an image role"
    raise ValueError(msg)


def intrinsics(camera_info: Any) -> Intrinsics:
    """Image size and pinhole intrinsics of a ``sensor_msgs/CameraInfo``."""
    # ROS 1 names the camera matrix K, ROS 2 k.
    matrix = camera_info.get("k", camera_info.get("K")) if isinstance(camera_info, dict) else None
    if matrix is None:
        matrix = getattr(camera_info, "k", None)
        matrix = field(camera_info, "K") if matrix is None else matrix
    k = np.asarray(matrix, dtype=np.float64).reshape(-1)
    if k.size != 9:
        msg = f"camera_info k has {k.size} values, needs 9"
        raise DecodeError(msg)
    width, height = int(field(camera_info, "width")), int(field(camera_info, "height"))
    return Intrinsics(
        fx=float(k[0]), fy=float(k[4]), cx=float(k[2]), cy=float(k[5]), width=width, height=height
    )


def candidate_values(candidate: Any) -> dict[str, Any]:
    """The candidate columns shared by ``candidates`` and ``picks``.

    ``cup_count`` is the number of activated cups (bits set in ``cup_mask``).
    """
    point, approach = field(candidate, "point"), field(candidate, "approach")
    cup_mask = int(field(candidate, "cup_mask"))
    return {
        "candidate_index": int(field(candidate, "candidate_index")),
        "target_instance_id": int(field(candidate, "target_instance_id")),
        "pixel_u": float(field(candidate, "pixel_u")),
        "pixel_v": float(field(candidate, "pixel_v")),
        "x": float(field(point, "x")),
        "y": float(field(point, "y")),
        "z": float(field(point, "z")),
        "approach_x": float(field(approach, "x")),
        "approach_y": float(field(approach, "y")),
        "approach_z": float(field(approach, "z")),
        "wrist_rotation": float(field(candidate, "wrist_rotation")),
        "cup_mask": cup_mask,
        "cup_count": cup_mask.bit_count(),
        "score": float(field(candidate, "score")),
    }


def float_list(values: Any) -> list[float]:
    return [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]


def int_list(values: Any) -> list[int]:
    return [int(v) for v in np.asarray(values, dtype=np.int64).reshape(-1)]
