"""Small logs for the reader tests, written with rosbags' and mcap's own writers.

Each writer returns a :class:`WrittenLog` (what was written per topic), so tests compare what the reader
yields against ground truth rather than against the reader itself.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer

from pickeval.schemas.typestore import ros1_typestore, ros2_typestore

if TYPE_CHECKING:
    from pathlib import Path

START_NS = 1_767_268_800_000_000_000  # 2026-01-01 12:00:00 UTC
PERIOD_NS = 100_000_000
ATTEMPT = "/picking/attempt"
IMAGE = "/camera/color/image_raw"
JSON_TOPIC = "/diagnostics/json"
PROTO_TOPIC = "/foxglove/scene"


@dataclass
class WrittenLog:
    path: Path
    counts: dict[str, int]
    types: dict[str, str]
    times: dict[str, list[int]] = field(default_factory=dict)
    payloads: dict[str, list[Any]] = field(default_factory=dict)  # what a test may compare values with

    @property
    def total(self) -> int:
        return sum(self.counts.values())


def _stamp(store: Any, ns: int) -> Any:
    return store.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(store: Any, ns: int, *, ros1: bool) -> Any:
    header = store.types["std_msgs/msg/Header"]
    if ros1:
        return header(seq=0, stamp=_stamp(store, ns), frame_id="camera")
    return header(stamp=_stamp(store, ns), frame_id="camera")


def make_attempt(store: Any, attempt_id: int, ns: int, *, ros1: bool = False) -> Any:
    t = store.types
    candidate = t["pickeval_msgs/msg/PickCandidate"](
        candidate_index=attempt_id % 3,
        target_instance_id=attempt_id + 1,
        pixel_u=10.5,
        pixel_v=20.25,
        point=t["geometry_msgs/msg/Point"](x=0.1, y=0.2, z=0.9),
        approach=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=1.0),
        wrist_rotation=0.5,
        cup_mask=0b101,
        score=0.75,
    )
    return t["pickeval_msgs/msg/PickAttempt"](
        header=_header(store, ns, ros1=ros1),
        cell_id="cell-a",
        attempt_id=attempt_id,
        scene_stamp=_stamp(store, ns - 1_000),
        policy="standard",
        candidate=candidate,
        cup_x=np.array([0.0, 0.02], dtype=np.float32),
        cup_y=np.array([0.0, -0.02], dtype=np.float32),
        cup_radius=0.01,
        tote_id="cell-a-T00001",
        propensity=1.0,
        policy_epsilon=float("nan"),
        policy_temperature=float("nan"),
    )


def image_bytes(index: int, width: int, height: int) -> bytes:
    # Incompressible pixels, so chunk sizes (and so truncation points) follow the image count.
    return np.random.default_rng(index).integers(0, 256, size=width * height * 3, dtype=np.uint8).tobytes()


def make_image(store: Any, index: int, ns: int, width: int, height: int, *, ros1: bool = False) -> Any:
    return store.types["sensor_msgs/msg/Image"](
        header=_header(store, ns, ros1=ros1),
        height=height,
        width=width,
        encoding="rgb8",
        is_bigendian=0,
        step=width * 3,
        data=np.frombuffer(image_bytes(index, width, height), dtype=np.uint8),
    )


def write_ros2_bag(
    path: Path,
    *,
    storage: str = "mcap",
    zstd: bool = False,
    attempts: int = 6,
    images: int = 4,
    width: int = 32,
    height: int = 24,
    start_ns: int = START_NS,
    garbage_attempts: int = 0,
    compression_mode: str | None = None,
) -> WrittenLog:
    """A rosbag2 directory; ``garbage_attempts`` extra attempt messages whose bytes are not CDR.

    ``zstd``: zstd MCAP chunks; ``compression_mode``: rosbag2's ``file`` or ``message`` compression.
    """
    store = ros2_typestore()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Ros2Writer(path, version=9, storage_plugin=plugin)
    if zstd:
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    elif compression_mode is not None:
        writer.set_compression(CompressionMode[compression_mode.upper()], CompressionFormat.ZSTD)
    log = WrittenLog(path, {}, {ATTEMPT: "pickeval_msgs/msg/PickAttempt", IMAGE: "sensor_msgs/msg/Image"})
    with writer:
        attempt_conn = writer.add_connection(ATTEMPT, "pickeval_msgs/msg/PickAttempt", typestore=store)
        image_conn = writer.add_connection(IMAGE, "sensor_msgs/msg/Image", typestore=store)
        events = [(start_ns + i * PERIOD_NS, ATTEMPT, i) for i in range(attempts)]
        events += [(start_ns + i * PERIOD_NS + 50_000_000, IMAGE, i) for i in range(images)]
        for ns, topic, i in sorted(events):
            if topic == ATTEMPT:
                msg = make_attempt(store, i, ns)
                writer.write(attempt_conn, ns, store.serialize_cdr(msg, "pickeval_msgs/msg/PickAttempt"))
            else:
                msg = make_image(store, i, ns, width, height)
                writer.write(image_conn, ns, store.serialize_cdr(msg, "sensor_msgs/msg/Image"))
            log.times.setdefault(topic, []).append(ns)
            log.payloads.setdefault(topic, []).append(i)
        for k in range(garbage_attempts):
            writer.write(attempt_conn, start_ns + (attempts + k) * PERIOD_NS, b"\x00\x01")
    log.counts = {ATTEMPT: attempts + garbage_attempts, IMAGE: images}
    return log


def write_ros1_bag(
    path: Path,
    *,
    attempts: int = 6,
    images: int = 4,
    width: int = 32,
    height: int = 24,
    chunk_threshold: int | None = None,
    compression: str | None = None,
) -> WrittenLog:
    store = ros1_typestore()
    writer = Ros1Writer(path)
    if chunk_threshold is not None:
        writer.chunk_threshold = chunk_threshold
    if compression is not None:
        writer.set_compression(Ros1Writer.CompressionFormat[compression.upper()])
    log = WrittenLog(path, {}, {ATTEMPT: "pickeval_msgs/msg/PickAttempt", IMAGE: "sensor_msgs/msg/Image"})
    with writer:
        attempt_conn = writer.add_connection(ATTEMPT, "pickeval_msgs/msg/PickAttempt", typestore=store)
        image_conn = writer.add_connection(IMAGE, "sensor_msgs/msg/Image", typestore=store)
        events = [(START_NS + i * PERIOD_NS, ATTEMPT, i) for i in range(attempts)]
        events += [(START_NS + i * PERIOD_NS + 50_000_000, IMAGE, i) for i in range(images)]
        for ns, topic, i in sorted(events):
            if topic == ATTEMPT:
                data = store.serialize_ros1(
                    make_attempt(store, i, ns, ros1=True), "pickeval_msgs/msg/PickAttempt"
                )
                writer.write(attempt_conn, ns, data)
            else:
                msg = make_image(store, i, ns, width, height, ros1=True)
                writer.write(image_conn, ns, store.serialize_ros1(msg, "sensor_msgs/msg/Image"))
            log.times.setdefault(topic, []).append(ns)
            log.payloads.setdefault(topic, []).append(i)
    log.counts = {ATTEMPT: attempts, IMAGE: images}
    return log


def write_json_mcap(path: Path, *, messages: int = 5, chunk_size: int = 1024 * 1024) -> WrittenLog:
    """A plain MCAP (no ROS profile): a json channel and a protobuf channel pickeval cannot decode."""
    log = WrittenLog(path, {}, {JSON_TOPIC: "diag.Status", PROTO_TOPIC: "foxglove.SceneUpdate"})
    with path.open("wb") as f:
        writer = McapWriter(f, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        writer.start(profile="", library="pickeval-tests")
        json_schema = writer.register_schema(
            name="diag.Status",
            encoding="jsonschema",
            data=json.dumps({"type": "object", "properties": {"level": {"type": "integer"}}}).encode(),
        )
        proto_schema = writer.register_schema(
            name="foxglove.SceneUpdate", encoding="protobuf", data=b"\x0a\x00"
        )
        json_channel = writer.register_channel(
            topic=JSON_TOPIC, message_encoding="json", schema_id=json_schema
        )
        proto_channel = writer.register_channel(
            topic=PROTO_TOPIC, message_encoding="protobuf", schema_id=proto_schema
        )
        for i in range(messages):
            ns = START_NS + i * PERIOD_NS
            payload = {"level": i, "name": f"sensor-{i}", "values": [i, i * 2]}
            writer.add_message(json_channel, log_time=ns, publish_time=ns, data=json.dumps(payload).encode())
            writer.add_message(proto_channel, log_time=ns + 1, publish_time=ns + 1, data=bytes([8, i]))
            log.payloads.setdefault(JSON_TOPIC, []).append(payload)
            log.payloads.setdefault(PROTO_TOPIC, []).append(bytes([8, i]))
        writer.finish()  # type: ignore[no-untyped-call]  # mcap's Writer.finish has no annotations
    log.counts = {JSON_TOPIC: messages, PROTO_TOPIC: messages}
    return log


def storage_file(bag_dir: Path) -> Path:
    """The single storage file of a bag directory written by rosbags."""
    (file,) = [p for p in bag_dir.iterdir() if p.suffix in (".mcap", ".db3")]
    return file


def truncated_copy(src: Path, dst: Path, fraction: float) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst
