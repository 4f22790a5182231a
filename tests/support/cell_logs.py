"""Small pick-cell logs for the ingest tests, written with rosbags' writers.

`write_cell_log` records a few scenes of the log contract (images, camera_info, segments, candidates,
attempt, outcome, sim truth, plus tf and diagnostics noise) in any of the formats the cell writes, with
configurable topic names and encodings (for foreign cells) and optional faults (for quarantine). It
returns what it wrote, so tests compare the lake against it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cache
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys import get_types_from_msg, get_typestore

from pickeval.ingest.topic_map import TopicMap, default_topic_map, dumps_topic_map
from pickeval.schemas.outcomes import OUTCOME_NAMES
from pickeval.schemas.typestore import (
    ROS1_STORE,
    ROS2_STORE,
    msg_definitions,
    ros1_typestore,
    ros2_typestore,
)

if TYPE_CHECKING:
    from pathlib import Path

    from rosbags.typesys.store import Typestore

START_NS = 1_767_268_800_000_000_000  # 2026-01-01 12:00:00 UTC
PERIOD_NS = 3_000_000_000
CANDIDATES_PER_SCENE = 3


@dataclass(frozen=True)
class Topics:
    color: str = "/camera/color/image_raw"
    depth: str = "/camera/depth/image_raw"
    camera_info: str = "/camera/color/camera_info"
    instances: str = "/perception/instances"
    segments: str = "/perception/segments"
    candidates: str = "/picking/candidates"
    attempt: str = "/picking/attempt"
    outcome: str = "/picking/outcome"
    sim_truth: str = "/sim/truth"


@dataclass(frozen=True)
class Faults:
    """Deliberate defects, each in one scene or attempt of the log."""

    orphan_attempt: bool = False  # an attempt whose scene_stamp matches no scene
    orphan_outcome: bool = False  # an outcome of an attempt id that was never attempted
    missing_outcome: bool = False  # the last attempt gets no outcome
    duplicate_color: bool = False  # scene 1's colour image is logged twice
    wrong_size_depth: bool = False  # scene 2's depth image is smaller than the others


@dataclass
class CellLog:
    """What `write_cell_log` wrote (after faults), for the assertions of a test."""

    path: Path
    cell_id: str
    scene_stamps: list[int] = field(default_factory=list)
    picks: dict[int, int] = field(default_factory=dict)  # attempt_id -> outcome code, linked picks only
    pick_scene: dict[int, int] = field(default_factory=dict)  # attempt_id -> scene stamp
    pick_tote: dict[int, str | None] = field(default_factory=dict)  # attempt_id -> tote id (None: not logged)
    candidates: int = 0
    segments: int = 0
    images: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)  # stamp -> role -> canonical


def scene_arrays(index: int, width: int, height: int) -> dict[str, np.ndarray]:
    """Deterministic colour (RGB uint8), depth (uint16 mm, 0 holes) and instances (uint16) of a scene."""
    rng = np.random.default_rng(index)
    rgb = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    depth = rng.integers(500, 900, (height, width), dtype=np.uint16)
    depth[rng.random((height, width)) < 0.05] = 0
    instances = (np.arange(width)[None, :] // max(width // 4, 1) + 1).astype(np.uint16).repeat(height, 0)
    return {"color": rgb, "depth": depth, "instances": instances}


@cache
def format_2_typestore(ros_version: int) -> Typestore:
    """The store of a recorder of lake format 2: ``pickeval_msgs`` as they were before
    ``PickAttempt.tote_id`` (and the propensity fields of format 4) and ``SimTruth.p_rider``, so its
    logs embed (and its ROS 1 md5sums hash) the older definitions."""
    store = get_typestore(ROS1_STORE if ros_version == 1 else ROS2_STORE)
    later = {
        "PickAttempt": [
            ["string", "tote_id"],
            ["float64", "propensity"],
            ["float64", "policy_epsilon"],
            ["float64", "policy_temperature"],
        ],
        "SimTruth": [["float32", "p_rider"]],
    }
    types = {}
    for name, text in msg_definitions().items():
        added = later.get(name.rsplit("/", 1)[-1])
        if added is not None:
            text = "\n".join(line for line in text.splitlines() if line.split("#")[0].split() not in added)
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


UNKNOWN_POLICY_SIDE: dict[str, Any] = {
    "propensity": float("nan"),
    "policy_epsilon": float("nan"),
    "policy_temperature": float("nan"),
}
"""The format 4 fields of ``PickAttempt`` of a cell that knows none of them (they read as nulls)."""


class _Messages:
    """Builds messages with the classes of the ROS 1 or ROS 2 typestore (format 2's: ``tote_ids=False``)."""

    def __init__(self, ros_version: int, *, tote_ids: bool = True) -> None:
        self.ros1 = ros_version == 1
        if tote_ids:
            self.store = ros1_typestore() if self.ros1 else ros2_typestore()
        else:
            self.store = format_2_typestore(ros_version)
        self.t = self.store.types

    def serialize(self, msg: Any) -> bytes:
        if self.ros1:
            return bytes(self.store.serialize_ros1(msg, msg.__msgtype__))
        return bytes(self.store.serialize_cdr(msg, msg.__msgtype__))

    def time(self, ns: int) -> Any:
        return self.t["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, ns: int) -> Any:
        header = self.t["std_msgs/msg/Header"]
        if self.ros1:
            return header(seq=0, stamp=self.time(ns), frame_id="camera")
        return header(stamp=self.time(ns), frame_id="camera")

    def image(self, ns: int, array: np.ndarray, encoding: str) -> Any:
        height, width = array.shape[:2]
        data = np.ascontiguousarray(array).view(np.uint8).reshape(-1)
        step = data.size // height
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(ns),
            height=height,
            width=width,
            encoding=encoding,
            is_bigendian=0,
            step=step,
            data=data,
        )

    def compressed(self, ns: int, rgb: np.ndarray, fmt: str) -> Any:
        ok, buf = cv2.imencode(f".{fmt}", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        assert ok
        return self.t["sensor_msgs/msg/CompressedImage"](
            header=self.header(ns), format=fmt, data=buf.reshape(-1)
        )

    def camera_info(self, ns: int, width: int, height: int) -> Any:
        k = np.array([500.0, 0, width / 2, 0, 500.0, height / 2, 0, 0, 1])
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        matrices = {"d": np.zeros(5), "k": k, "r": np.eye(3).reshape(-1), "p": np.zeros(12)}
        if self.ros1:
            matrices = {key.upper(): value for key, value in matrices.items()}
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(ns),
            height=height,
            width=width,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
            **matrices,
        )

    def candidate(self, index: int, scene: int) -> Any:
        point = self.t["geometry_msgs/msg/Point"](x=0.01 * index, y=0.02 * scene, z=0.8)
        approach = self.t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=1.0)
        return self.t["pickeval_msgs/msg/PickCandidate"](
            candidate_index=index,
            target_instance_id=index + 1,
            pixel_u=10.0 + index,
            pixel_v=20.0 + scene,
            point=point,
            approach=approach,
            wrist_rotation=0.1 * index,
            cup_mask=0b101 + index,
            score=1.0 - 0.1 * index,
        )


def write_cell_log(
    path: Path,
    *,
    fmt: str = "ros2-mcap",
    scenes: int = 4,
    cell_id: str = "cell-t",
    width: int = 64,
    height: int = 48,
    start_ns: int = START_NS,
    topics: Topics = Topics(),
    color: str = "rgb8",
    depth: str = "16UC1",
    instances: str = "16UC1",
    sim_truth: bool = True,
    noise: bool = True,
    faults: Faults = Faults(),
    tote_ids: bool = True,
    policy: str = "standard",
) -> CellLog:
    """Write a log of ``scenes`` captures, one attempt each, to ``path`` in format ``fmt``.

    Two scenes share a tote (``<cell_id>-tote-<k>``); ``tote_ids=False`` writes the log as a recorder of
    lake format 2 did, whose ``PickAttempt`` has no ``tote_id`` field.
    """
    m = _Messages(1 if fmt == "ros1" else 2, tote_ids=tote_ids)
    log = CellLog(path=path, cell_id=cell_id)
    records: list[tuple[int, str, str, Any]] = []  # (log time, topic, msgtype, message)

    def put(ns: int, topic: str, msg: Any) -> None:
        records.append((ns, topic, msg.__msgtype__, msg))

    for i in range(scenes):
        stamp = start_ns + i * PERIOD_NS
        log.scene_stamps.append(stamp)
        arrays = scene_arrays(i, width, height)
        log.images[stamp] = arrays
        if color in ("jpeg", "png"):
            put(stamp + 10_000_000, topics.color, m.compressed(stamp, arrays["color"], color))
        else:
            rgb = arrays["color"] if color == "rgb8" else arrays["color"][:, :, ::-1]
            put(stamp + 10_000_000, topics.color, m.image(stamp, rgb, color))
        if faults.duplicate_color and i == 1:
            put(stamp + 15_000_000, topics.color, m.image(stamp, arrays["color"], color))
        depth_array: np.ndarray = arrays["depth"]
        if depth == "32FC1":
            depth_array = depth_array.astype(np.float32) / np.float32(1000.0)
        if faults.wrong_size_depth and i == 2:
            depth_array = depth_array[: height // 2, : width // 2]
        put(stamp + 12_000_000, topics.depth, m.image(stamp, depth_array, depth))
        put(stamp + 11_000_000, topics.camera_info, m.camera_info(stamp, width, height))
        ids = arrays["instances"] if instances == "16UC1" else arrays["instances"].astype(np.int32)
        put(stamp + 30_000_000, topics.instances, m.image(stamp, ids, instances))
        segments = [
            m.t["pickeval_msgs/msg/Segment"](
                instance_id=k + 1, semantic_class=k % 9, confidence=0.9, pixel_count=100
            )
            for k in range(4)
        ]
        put(
            stamp + 31_000_000,
            topics.segments,
            m.t["pickeval_msgs/msg/SegmentArray"](header=m.header(stamp), cell_id=cell_id, segments=segments),
        )
        log.segments += len(segments)
        candidates = [m.candidate(k, i) for k in range(CANDIDATES_PER_SCENE)]
        put(
            stamp + 40_000_000,
            topics.candidates,
            m.t["pickeval_msgs/msg/PickCandidateArray"](
                header=m.header(stamp), cell_id=cell_id, candidates=candidates
            ),
        )
        log.candidates += len(candidates)

        attempt_id = 100 + i + (start_ns - START_NS) // PERIOD_NS  # increasing per cell, as in a real cell
        scene_stamp = stamp + 1_000_000_000 if faults.orphan_attempt and i == 0 else stamp
        tote = f"{cell_id}-tote-{i // 2}"
        put(
            stamp + 500_000_000,
            topics.attempt,
            m.t["pickeval_msgs/msg/PickAttempt"](
                header=m.header(stamp + 500_000_000),
                cell_id=cell_id,
                attempt_id=attempt_id,
                scene_stamp=m.time(scene_stamp),
                policy=policy,
                candidate=candidates[i % CANDIDATES_PER_SCENE],
                cup_x=np.array([0.0, 0.02, 0.04], np.float32),
                cup_y=np.zeros(3, np.float32),
                cup_radius=0.01,
                # Fields of later formats; a standard cell that logs no propensity (NaN: null).
                **({"tote_id": tote, **UNKNOWN_POLICY_SIDE} if tote_ids else {}),
            ),
        )
        code = i % 7
        has_outcome = not (faults.missing_outcome and i == scenes - 1)
        if has_outcome:
            put(
                stamp + 1_500_000_000,
                topics.outcome,
                m.t["pickeval_msgs/msg/PickOutcome"](
                    header=m.header(stamp + 1_500_000_000),
                    cell_id=cell_id,
                    attempt_id=attempt_id,
                    code=code,
                    code_name=_CODE_NAMES[code],
                    lifted_instance_ids=np.array([1], np.uint32),
                    duration=1.0,
                ),
            )
        if sim_truth:
            put(
                stamp + 1_501_000_000,
                topics.sim_truth,
                m.t["pickeval_msgs/msg/SimTruth"](
                    header=m.header(stamp + 1_501_000_000),
                    cell_id=cell_id,
                    attempt_id=attempt_id,
                    target_item=7,
                    cup_seal=np.array([0.9, 0.8], np.float32),
                    cup_item=np.array([7, 7], np.uint32),
                    lift_force=10.0,
                    required_force=5.0,
                    force_margin=1.0,
                    torque_margin=0.5,
                    lifted_items=np.array([7], np.uint32),
                    p_success=0.9,
                    code_name=_CODE_NAMES[code],
                    target_class=3,
                    porosity=0.0,
                    wrap=0.0,
                    mass=0.8,
                    nominal_mass=0.6,
                    com_x=0.01,
                    com_y=-0.005,
                    com_pick_distance=0.02,
                    compliance=0.05,
                    fragility=0.5,
                    fill=0.75,
                    p_success_benign=0.95,
                    **({"p_rider": 0.01} if tote_ids else {}),
                ),
            )
        if has_outcome and scene_stamp == stamp:
            log.picks[attempt_id] = code
            log.pick_scene[attempt_id] = stamp
            log.pick_tote[attempt_id] = tote if tote_ids else None
        if noise:
            # ROS 1 Noetic's store has no tf2_msgs; a String stands in for the noise topic there.
            if m.ros1:
                put(stamp + 100_000_000, "/tf", m.t["std_msgs/msg/String"](data="tf"))
            else:
                put(stamp + 100_000_000, "/tf", m.t["tf2_msgs/msg/TFMessage"](transforms=[]))
            put(
                stamp + 200_000_000,
                "/diagnostics",
                m.t["diagnostic_msgs/msg/DiagnosticArray"](header=m.header(stamp), status=[]),
            )
    if faults.orphan_outcome:
        last = start_ns + scenes * PERIOD_NS
        put(
            last,
            topics.outcome,
            m.t["pickeval_msgs/msg/PickOutcome"](
                header=m.header(last),
                cell_id=cell_id,
                attempt_id=999,
                code=0,
                code_name="success",
                lifted_instance_ids=np.array([], np.uint32),
                duration=1.0,
            ),
        )
    records.sort(key=lambda r: r[0])
    _write(path, fmt, m, records)
    return log


_CODE_NAMES = OUTCOME_NAMES


def _write(path: Path, fmt: str, m: _Messages, records: list[tuple[int, str, str, Any]]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "ros1":
        with Ros1Writer(path) as writer:
            conns: dict[str, Any] = {}
            for ns, topic, msgtype, msg in records:
                if topic not in conns:
                    conns[topic] = writer.add_connection(topic, msgtype, typestore=m.store)
                writer.write(conns[topic], ns, m.serialize(msg))
        return
    plugins = {"ros2-mcap": StoragePlugin.MCAP, "ros2-sqlite3": StoragePlugin.SQLITE3}
    with Ros2Writer(path, version=8, storage_plugin=plugins[fmt]) as writer:
        conns = {}
        for ns, topic, msgtype, msg in records:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=m.store)
            writer.write(conns[topic], ns, m.serialize(msg))


def any_size_map() -> TopicMap:
    """The synthetic cell's map without its 612x512 image size, for the small images of these logs."""
    return replace(default_topic_map(), image_width=None, image_height=None)


def write_any_size_map(path: Path) -> Path:
    """`any_size_map` as a TOML file, for tests that run the command line."""
    path.write_text(dumps_topic_map(any_size_map()))
    return path
