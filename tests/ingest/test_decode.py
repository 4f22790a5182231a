from __future__ import annotations

import base64
from dataclasses import is_dataclass
from types import SimpleNamespace
from typing import Any

import cv2
import numpy as np
import pytest

from pickeval.errors import DecodeError
from pickeval.ingest import decode
from pickeval.schemas.camera import Intrinsics
from pickeval.schemas.typestore import ros1_typestore, ros2_typestore

T = ros2_typestore().types


def _header(ns: int = 1_000_000_123) -> Any:
    time = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return T["std_msgs/msg/Header"](stamp=time, frame_id="cam")


def _image(array: np.ndarray, encoding: str, *, pad: int = 0, bigendian: bool = False) -> Any:
    height, width = array.shape[:2]
    data = array.astype(array.dtype.newbyteorder(">")) if bigendian else array
    rows = np.ascontiguousarray(data).view(np.uint8).reshape(height, -1)
    rows = np.pad(rows, ((0, 0), (0, pad)))
    return T["sensor_msgs/msg/Image"](
        header=_header(), height=height, width=width, encoding=encoding, is_bigendian=int(bigendian),
        step=rows.shape[1], data=rows.reshape(-1),
    )  # fmt: skip


RNG = np.random.default_rng(0)
RGB = RNG.integers(0, 256, (6, 5, 3), dtype=np.uint8)
DEPTH_MM = RNG.integers(1, 5000, (6, 5), dtype=np.uint16)


def test_rgb8_passes_through_and_bgr8_is_swapped_to_rgb() -> None:
    assert np.array_equal(decode.decode_color(_image(RGB, "rgb8"), "rgb8"), RGB)
    assert np.array_equal(decode.decode_color(_image(RGB[:, :, ::-1], "bgr8"), "bgr8"), RGB)


def test_row_padding_is_removed() -> None:
    assert np.array_equal(decode.decode_color(_image(RGB, "rgb8", pad=7), "rgb8"), RGB)
    assert np.array_equal(decode.decode_depth(_image(DEPTH_MM, "16UC1", pad=2), "16UC1"), DEPTH_MM)


def test_big_endian_depth_is_read_in_native_order() -> None:
    out = decode.decode_depth(_image(DEPTH_MM, "16UC1", bigendian=True), "16UC1")
    assert out.dtype == np.uint16
    assert np.array_equal(out, DEPTH_MM)


def test_depth_in_metres_becomes_millimetres_and_invalid_becomes_zero() -> None:
    metres = DEPTH_MM.astype(np.float32) / np.float32(1000.0)
    metres[0, 0], metres[0, 1], metres[0, 2], metres[0, 3] = np.nan, -1.0, np.inf, 70.0
    out = decode.decode_depth(_image(metres, "32FC1"), "32FC1")
    assert out.dtype == np.uint16
    assert list(out[0, :4]) == [0, 0, 0, 0]
    assert np.array_equal(out[1:], DEPTH_MM[1:])


def test_instances_32sc1_are_narrowed_and_out_of_range_ids_refused() -> None:
    ids = np.arange(30, dtype=np.int32).reshape(6, 5)
    out = decode.decode_instances(_image(ids, "32SC1"), "32SC1")
    assert out.dtype == np.uint16
    assert np.array_equal(out, ids)
    ids[0, 0] = 70_000
    with pytest.raises(DecodeError, match=r"0\.\.65535"):
        decode.decode_instances(_image(ids, "32SC1"), "32SC1")


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_compressed_colour_is_decoded_to_rgb(fmt: str) -> None:
    smooth = np.zeros((32, 40, 3), np.uint8)
    smooth[..., 0], smooth[..., 1], smooth[..., 2] = 200, np.arange(40)[None, :] * 5, 30
    ok, buf = cv2.imencode(f".{fmt}", cv2.cvtColor(smooth, cv2.COLOR_RGB2BGR))
    assert ok
    msg = T["sensor_msgs/msg/CompressedImage"](header=_header(), format=fmt, data=buf.reshape(-1))
    out = decode.decode_color(msg, fmt)
    assert out.shape == smooth.shape
    error = np.abs(out.astype(int) - smooth.astype(int)).mean()
    assert error == 0 if fmt == "png" else error < 3  # JPEG is lossy, but channels must not be swapped


def test_undecodable_compressed_data_is_a_decode_error() -> None:
    msg = T["sensor_msgs/msg/CompressedImage"](header=_header(), format="jpeg", data=np.zeros(10, np.uint8))
    with pytest.raises(DecodeError, match="could not be decoded"):
        decode.decode_color(msg, "jpeg")


def test_wrong_encoding_and_short_data_are_decode_errors() -> None:
    with pytest.raises(DecodeError, match="encoding 'rgb8', the topic map expects '16UC1'"):
        decode.decode_depth(_image(RGB, "rgb8"), "16UC1")
    short = _image(RGB, "rgb8")
    short.data = short.data[:-1]
    with pytest.raises(DecodeError, match="needs 90"):
        decode.decode_color(short, "rgb8")


def test_json_messages_are_read_like_dataclasses() -> None:
    msg = {
        "header": {"stamp": {"sec": 3, "nanosec": 5}},
        "height": 6, "width": 5, "encoding": "16UC1", "is_bigendian": 0, "step": 10,
        "data": base64.b64encode(DEPTH_MM.tobytes()).decode(),
    }  # fmt: skip
    assert decode.header_stamp_ns(msg) == 3_000_000_005
    assert np.array_equal(decode.decode_depth(msg, "16UC1"), DEPTH_MM)
    with pytest.raises(DecodeError, match="no field 'width'"):
        decode.field({"height": 1}, "width")


def test_intrinsics_of_ros1_and_ros2_camera_info() -> None:
    k = [500.0, 0, 320.5, 0, 501.0, 240.5, 0, 0, 1]
    ros2 = SimpleNamespace(width=640, height=480, k=np.array(k))
    ros1_type = ros1_typestore().types["sensor_msgs/msg/CameraInfo"]
    assert is_dataclass(ros1_type)  # rosbags generates its message classes as dataclasses
    assert "K" in ros1_type.__dataclass_fields__
    ros1 = SimpleNamespace(width=640, height=480, K=np.array(k))
    expected = Intrinsics(fx=500.0, fy=501.0, cx=320.5, cy=240.5, width=640, height=480)
    assert decode.intrinsics(ros2) == expected
    assert decode.intrinsics(ros1) == expected


def test_candidate_values_count_the_activated_cups() -> None:
    point = SimpleNamespace(x=1.0, y=2.0, z=3.0)
    approach = SimpleNamespace(x=0.0, y=0.0, z=1.0)
    candidate = SimpleNamespace(
        candidate_index=4, target_instance_id=9, pixel_u=1.5, pixel_v=2.5, point=point, approach=approach,
        wrist_rotation=0.3, cup_mask=0b1011, score=0.7,
    )  # fmt: skip
    values = decode.candidate_values(candidate)
    assert values["cup_count"] == 3
    assert (values["x"], values["approach_z"], values["target_instance_id"]) == (1.0, 1.0, 9)
