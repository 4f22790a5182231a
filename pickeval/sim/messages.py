"""Build the log contract's messages for one scene, for a ROS 1 or a ROS 2 typestore."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from pickeval.schemas.gripper import active_cups
from pickeval.schemas.outcomes import Outcome
from pickeval.sim.cell import NS, Scene

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

    from pickeval.sim.config import CellConfig

COLOR_TOPIC = "/camera/color/image_raw"
DEPTH_TOPIC = "/camera/depth/image_raw"
CAMERA_INFO_TOPIC = "/camera/color/camera_info"
INSTANCES_TOPIC = "/perception/instances"
SEGMENTS_TOPIC = "/perception/segments"
CANDIDATES_TOPIC = "/picking/candidates"
ATTEMPT_TOPIC = "/picking/attempt"
OUTCOME_TOPIC = "/picking/outcome"
TRUTH_TOPIC = "/sim/truth"
CANDIDATE_TRUTH_TOPIC = "/sim/candidate_truth"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
DIAGNOSTICS_TOPIC = "/diagnostics"
HEARTBEAT_TOPIC = "/cell/heartbeat"
NAN = float("nan")  # a float field the cell has no value for (a policy parameter of another policy)

TOPIC_TYPES: dict[str, str] = {
    COLOR_TOPIC: "sensor_msgs/msg/Image",
    DEPTH_TOPIC: "sensor_msgs/msg/Image",
    CAMERA_INFO_TOPIC: "sensor_msgs/msg/CameraInfo",
    INSTANCES_TOPIC: "sensor_msgs/msg/Image",
    SEGMENTS_TOPIC: "pickeval_msgs/msg/SegmentArray",
    CANDIDATES_TOPIC: "pickeval_msgs/msg/PickCandidateArray",
    ATTEMPT_TOPIC: "pickeval_msgs/msg/PickAttempt",
    OUTCOME_TOPIC: "pickeval_msgs/msg/PickOutcome",
    TRUTH_TOPIC: "pickeval_msgs/msg/SimTruth",
    CANDIDATE_TRUTH_TOPIC: "pickeval_msgs/msg/CandidateTruth",
    TF_TOPIC: "tf2_msgs/msg/TFMessage",
    TF_STATIC_TOPIC: "tf2_msgs/msg/TFMessage",
    DIAGNOSTICS_TOPIC: "diagnostic_msgs/msg/DiagnosticArray",
    HEARTBEAT_TOPIC: "std_msgs/msg/Header",
}


def logged_topics(config: CellConfig) -> dict[str, str]:
    """The topics (and their types) a cell of ``config`` writes: the per-candidate truth only when it
    logs it, so a log without it has no empty connection."""
    if config.candidate_truth:
        return dict(TOPIC_TYPES)
    return {t: m for t, m in TOPIC_TYPES.items() if t != CANDIDATE_TRUTH_TOPIC}


CAMERA_FRAME = "camera_color_optical_frame"
# Log-time latencies after the capture stamp: the camera driver, the perception, the picker.
CAMERA_LATENCY_NS = 30_000_000
PERCEPTION_LATENCY_NS = 120_000_000
PLANNER_LATENCY_NS = 200_000_000


@dataclass(frozen=True)
class Record:
    topic: str
    log_time_ns: int
    message: Any


class MessageFactory:
    """Message objects of one typestore (ROS 1 headers carry ``seq``, ROS 1 CameraInfo upper-case fields)."""

    def __init__(self, store: Typestore, *, ros_version: int, config: CellConfig) -> None:
        self.store = store
        self.ros1 = ros_version == 1
        self.cfg = config
        self.t = store.types
        self._seq = 0

    def time(self, ns: int) -> Any:
        return self.t["builtin_interfaces/msg/Time"](sec=ns // NS, nanosec=ns % NS)

    def header(self, ns: int, frame_id: str = CAMERA_FRAME) -> Any:
        header = self.t["std_msgs/msg/Header"]
        if self.ros1:
            self._seq += 1
            return header(seq=self._seq, stamp=self.time(ns), frame_id=frame_id)
        return header(stamp=self.time(ns), frame_id=frame_id)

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

    def camera_info(self, ns: int) -> Any:
        cam = self.cfg.camera.intrinsics
        k = np.array(cam.matrix(), dtype=np.float64)
        r = np.eye(3).reshape(-1)
        p = np.array([cam.fx, 0, cam.cx, 0, 0, cam.fy, cam.cy, 0, 0, 0, 1, 0], dtype=np.float64)
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        fields = dict(
            header=self.header(ns),
            height=cam.height,
            width=cam.width,
            distortion_model="plumb_bob",
            binning_x=0,
            binning_y=0,
            roi=roi,
        )
        d = np.zeros(5, dtype=np.float64)
        if self.ros1:
            fields.update(D=d, K=k, R=r, P=p)
        else:
            fields.update(d=d, k=k, r=r, p=p)
        return self.t["sensor_msgs/msg/CameraInfo"](**fields)

    def candidate(self, c: Any) -> Any:
        point = self.t["geometry_msgs/msg/Point"](x=c.point[0], y=c.point[1], z=c.point[2])
        approach = self.t["geometry_msgs/msg/Vector3"](x=c.approach[0], y=c.approach[1], z=c.approach[2])
        return self.t["pickeval_msgs/msg/PickCandidate"](
            candidate_index=c.index,
            target_instance_id=c.target_instance_id,
            pixel_u=c.pixel_u,
            pixel_v=c.pixel_v,
            point=point,
            approach=approach,
            wrist_rotation=c.wrist_rotation,
            cup_mask=c.cup_mask,
            score=c.score,
        )

    def transform(
        self,
        ns: int,
        parent: str,
        child: str,
        xyz: tuple[float, float, float],
        quat: tuple[float, float, float, float],
    ) -> Any:
        t = self.t
        return t["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](
                translation=t["geometry_msgs/msg/Vector3"](x=xyz[0], y=xyz[1], z=xyz[2]),
                rotation=t["geometry_msgs/msg/Quaternion"](x=quat[0], y=quat[1], z=quat[2], w=quat[3]),
            ),
        )

    def static_transforms(self, ns: int) -> Record:
        cam = self.cfg.camera
        tf = self.transform(
            ns, "cell_base", CAMERA_FRAME, (0.0, 0.0, cam.floor_distance_m), (1.0, 0.0, 0.0, 0.0)
        )
        return Record(TF_STATIC_TOPIC, ns, self.t["tf2_msgs/msg/TFMessage"](transforms=[tf]))

    def diagnostics(self, ns: int, scene: Scene) -> Record:
        t = self.t
        level = np.uint8(0) if scene.items_in_tote > 3 else np.uint8(1)
        values = [
            t["diagnostic_msgs/msg/KeyValue"](key="items_in_tote", value=str(scene.items_in_tote)),
            t["diagnostic_msgs/msg/KeyValue"](
                key="vacuum_kpa", value=f"{-60.0 - (scene.index % 7) * 0.3:.1f}"
            ),
        ]
        status = t["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level,
            name=f"{self.cfg.cell_id}/vacuum",
            message="ok" if level == 0 else "tote low",
            hardware_id=self.cfg.cell_id,
            values=values,
        )
        return Record(
            DIAGNOSTICS_TOPIC,
            ns,
            t["diagnostic_msgs/msg/DiagnosticArray"](header=self.header(ns, ""), status=[status]),
        )

    def target_properties(self, scene: Scene) -> dict[str, Any]:
        """The hidden properties of the scene's target, as ``SimTruth`` fields."""
        item = scene.target
        if item is None:
            msg = f"attempt {scene.attempt_id}: a pick without a target item"
            raise RuntimeError(msg)
        container = item.class_name in ("bottle", "transparent")
        return dict(
            target_class=item.semantic_class,
            porosity=item.porosity,
            wrap=item.wrap,
            mass=item.mass_kg,
            nominal_mass=item.nominal_mass_kg,
            com_x=item.com_offset_m[0],
            com_y=item.com_offset_m[1],
            com_pick_distance=scene.com_pick_distance_m,
            compliance=item.compliance,
            fragility=item.fragility,
            fill=item.fill if container else float("nan"),
            p_success_benign=scene.p_success_benign,
            p_rider=scene.physics.p_rider if scene.physics is not None else float("nan"),
        )

    def candidate_truth(self, scene: Scene) -> Record:
        """Every candidate's outcome distribution (``CandidateTruth``), logged with the candidates."""
        assert scene.candidate_truth is not None
        s = scene.stamp_ns
        probabilities = scene.candidate_truth.probabilities.astype(np.float32)
        columns = {f"p_{o.code_name}": probabilities[:, int(o)].copy() for o in Outcome}
        return Record(
            CANDIDATE_TRUTH_TOPIC,
            s + PLANNER_LATENCY_NS,
            self.t["pickeval_msgs/msg/CandidateTruth"](
                header=self.header(s),
                cell_id=self.cfg.cell_id,
                scene_stamp=self.time(s),
                candidate_index=np.array([c.index for c in scene.candidates], dtype=np.uint32),
                **columns,
            ),
        )

    def scene_records(self, scene: Scene) -> list[Record]:
        """Every message of one scene, in log-time order."""
        t = self.t
        cfg = self.cfg
        s = scene.stamp_ns
        seg = scene.segmentation
        segments = [
            t["pickeval_msgs/msg/Segment"](
                instance_id=int(i), semantic_class=int(c), confidence=float(conf), pixel_count=int(px)
            )
            for i, c, conf, px in zip(
                seg.segment_ids, seg.segment_class, seg.segment_confidence, seg.segment_pixels, strict=True
            )
        ]
        records = [
            Record(COLOR_TOPIC, s + CAMERA_LATENCY_NS, self.image(s, scene.rgb, "rgb8")),
            Record(DEPTH_TOPIC, s + CAMERA_LATENCY_NS, self.image(s, scene.depth_mm, "16UC1")),
            Record(CAMERA_INFO_TOPIC, s + CAMERA_LATENCY_NS, self.camera_info(s)),
            Record(INSTANCES_TOPIC, s + PERCEPTION_LATENCY_NS, self.image(s, seg.instances, "16UC1")),
            Record(
                SEGMENTS_TOPIC,
                s + PERCEPTION_LATENCY_NS,
                t["pickeval_msgs/msg/SegmentArray"](
                    header=self.header(s), cell_id=cfg.cell_id, segments=segments
                ),
            ),
            Record(
                CANDIDATES_TOPIC,
                s + PLANNER_LATENCY_NS,
                t["pickeval_msgs/msg/PickCandidateArray"](
                    header=self.header(s),
                    cell_id=cfg.cell_id,
                    candidates=[self.candidate(c) for c in scene.candidates],
                ),
            ),
            Record(HEARTBEAT_TOPIC, s, self.header(s, cfg.cell_id)),
        ]
        if scene.index % 10 == 0:
            records.append(self.diagnostics(s + 1_000_000, scene))
        if scene.candidate_truth is not None:
            records.append(self.candidate_truth(scene))
        executed = scene.executed
        if executed is not None and scene.outcome is not None and scene.physics is not None:
            cups = np.asarray(cfg.gripper.cups, dtype=np.float32)
            policy = scene.policy or cfg.policy
            records.append(
                Record(
                    ATTEMPT_TOPIC,
                    scene.attempt_ns,
                    t["pickeval_msgs/msg/PickAttempt"](
                        header=self.header(scene.attempt_ns, "cell_base"),
                        cell_id=cfg.cell_id,
                        attempt_id=scene.attempt_id,
                        scene_stamp=self.time(s),
                        policy=scene.policy or cfg.policy,
                        candidate=self.candidate(executed),
                        cup_x=cups[:, 0].copy(),
                        cup_y=cups[:, 1].copy(),
                        cup_radius=cfg.gripper.cup_radius_m,
                        tote_id=scene.tote_id,
                        propensity=scene.propensity,
                        policy_epsilon=cfg.policy_epsilon if policy == "epsilon-greedy" else NAN,
                        policy_temperature=cfg.policy_temperature if policy == "softmax" else NAN,
                    ),
                )
            )
            half = executed.wrist_rotation / 2
            tool = self.transform(
                scene.attempt_ns,
                CAMERA_FRAME,
                "tool0",
                executed.point,
                (0.0, 0.0, float(np.sin(half)), float(np.cos(half))),
            )
            records.append(
                Record(TF_TOPIC, scene.attempt_ns + 1_000_000, t["tf2_msgs/msg/TFMessage"](transforms=[tool]))
            )
            records.append(
                Record(
                    OUTCOME_TOPIC,
                    scene.outcome_ns,
                    t["pickeval_msgs/msg/PickOutcome"](
                        header=self.header(scene.outcome_ns, "cell_base"),
                        cell_id=cfg.cell_id,
                        attempt_id=scene.attempt_id,
                        code=int(scene.outcome),
                        code_name=scene.outcome.code_name,
                        lifted_instance_ids=np.array(scene.lifted_instance_ids, dtype=np.uint32),
                        duration=float((scene.outcome_ns - scene.attempt_ns) / NS),
                    ),
                )
            )
            ph = scene.physics
            active = active_cups(executed.cup_mask, len(cfg.gripper.cups))
            if len(active) != len(ph.cups):
                msg = f"attempt {scene.attempt_id}: {len(active)} active cups but physics of {len(ph.cups)}"
                raise RuntimeError(msg)
            records.append(
                Record(
                    TRUTH_TOPIC,
                    scene.outcome_ns,
                    t["pickeval_msgs/msg/SimTruth"](
                        header=self.header(scene.outcome_ns, "cell_base"),
                        cell_id=cfg.cell_id,
                        attempt_id=scene.attempt_id,
                        target_item=scene.target_uid,
                        cup_seal=np.array([c.seal for c in ph.cups], dtype=np.float32),
                        cup_item=np.array([max(c.uid, 0) for c in ph.cups], dtype=np.uint32),
                        lift_force=ph.lift_force,
                        required_force=ph.required_force,
                        force_margin=ph.force_margin,
                        torque_margin=ph.torque_margin,
                        lifted_items=np.array(scene.lifted_uids, dtype=np.uint32),
                        p_success=ph.p_success,
                        code_name=scene.outcome.code_name,
                        **self.target_properties(scene),
                    ),
                )
            )
        records.sort(key=lambda r: r.log_time_ns)
        return records
