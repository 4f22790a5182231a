"""Topic maps: which topic of a log plays which role of the log contract, and how it is encoded.

A topic map is a small TOML file, one per kind of cell::

    name = "synthetic-cell"
    # cell_id = "cell-a"            # optional: overrides the cell id found in the messages
    association_tolerance_ms = 5.0  # images of one capture may differ this much in header stamp
    image_width = 612               # optional: images of another size go to quarantine
    image_height = 512

    [roles.color]
    topic = "/camera/color/image_raw"
    encoding = "rgb8"               # rgb8 | bgr8 (sensor_msgs/Image), jpeg | png (CompressedImage)

    [roles.depth]
    topic = "/camera/depth/image_raw"
    encoding = "16UC1"              # 16UC1 (millimetres) | 32FC1 (metres)

The synthetic cell's map (``topic_maps/synthetic-cell.toml``) is the default.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

COLOR, DEPTH, CAMERA_INFO, INSTANCES = "color", "depth", "camera_info", "instances"
SEGMENTS, CANDIDATES, ATTEMPT, OUTCOME, SIM_TRUTH = (
    "segments",
    "candidates",
    "attempt",
    "outcome",
    "sim_truth",
)

IMAGE_ROLES: tuple[str, ...] = (COLOR, DEPTH, INSTANCES)
SCENE_ROLES: tuple[str, ...] = (COLOR, DEPTH, CAMERA_INFO, INSTANCES, SEGMENTS, CANDIDATES)
"""Roles whose messages carry the capture stamp of their scene in ``header.stamp``."""

ENCODINGS: dict[str, tuple[str, ...]] = {
    COLOR: ("rgb8", "bgr8", "jpeg", "png"),
    DEPTH: ("16UC1", "32FC1"),
    INSTANCES: ("16UC1", "32SC1"),
}
"""Allowed encodings per image role; the other roles have none."""

COMPRESSED_ENCODINGS = ("jpeg", "png")

_MSGTYPES: dict[str, str] = {
    COLOR: "sensor_msgs/msg/Image",
    DEPTH: "sensor_msgs/msg/Image",
    INSTANCES: "sensor_msgs/msg/Image",
    CAMERA_INFO: "sensor_msgs/msg/CameraInfo",
    SEGMENTS: "pickeval_msgs/msg/SegmentArray",
    CANDIDATES: "pickeval_msgs/msg/PickCandidateArray",
    ATTEMPT: "pickeval_msgs/msg/PickAttempt",
    OUTCOME: "pickeval_msgs/msg/PickOutcome",
    SIM_TRUTH: "pickeval_msgs/msg/SimTruth",
}
ROLES: tuple[str, ...] = tuple(_MSGTYPES)

DEFAULT_MAP_NAME = "synthetic-cell"
_TOP_KEYS = {"name", "cell_id", "association_tolerance_ms", "image_width", "image_height", "roles"}
_ROLE_KEYS = {"topic", "encoding"}


class TopicMapError(ValueError):
    """A topic map file is malformed; the message names the file, the key and the fix."""


@dataclass(frozen=True)
class RoleBinding:
    """One role of the log contract bound to a topic of the log."""

    role: str
    topic: str
    encoding: str | None = None

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            msg = f"unknown role {self.role!r}; roles: {', '.join(ROLES)}"
            raise TopicMapError(msg)
        if not self.topic.startswith("/"):
            msg = f"roles.{self.role}.topic must be an absolute topic name such as '/camera/...'"
            raise TopicMapError(msg)
        allowed = ENCODINGS.get(self.role)
        if allowed is None and self.encoding is not None:
            msg = f"roles.{self.role} takes no encoding (got {self.encoding!r}); remove the key"
            raise TopicMapError(msg)
        if allowed is not None and self.encoding not in allowed:
            msg = f"roles.{self.role}.encoding must be one of {', '.join(allowed)}, got {self.encoding!r}"
            raise TopicMapError(msg)

    @property
    def msgtype(self) -> str:
        """The message type this binding expects on its topic."""
        if self.encoding in COMPRESSED_ENCODINGS:
            return "sensor_msgs/msg/CompressedImage"
        return _MSGTYPES[self.role]


@dataclass(frozen=True)
class TopicMap:
    """Which topic plays which role, the encodings, and the association settings of one kind of cell."""

    name: str
    bindings: tuple[RoleBinding, ...]
    cell_id: str | None = None
    association_tolerance_ns: int = 5_000_000
    image_width: int | None = None
    image_height: int | None = None
    _by_role: dict[str, RoleBinding] = field(init=False, repr=False, compare=False)
    _by_topic: dict[str, RoleBinding] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.bindings:
            msg = f"topic map {self.name!r} binds no role; add at least one [roles.<role>] table"
            raise TopicMapError(msg)
        by_role: dict[str, RoleBinding] = {}
        by_topic: dict[str, RoleBinding] = {}
        for binding in self.bindings:
            if binding.role in by_role:
                msg = f"topic map {self.name!r} binds role {binding.role!r} twice"
                raise TopicMapError(msg)
            if binding.topic in by_topic:
                other = by_topic[binding.topic].role
                msg = f"topic {binding.topic!r} is bound to both {other!r} and {binding.role!r}; bind it once"
                raise TopicMapError(msg)
            by_role[binding.role] = binding
            by_topic[binding.topic] = binding
        if self.association_tolerance_ns < 0:
            msg = f"association_tolerance_ms must be >= 0, got {self.association_tolerance_ns / 1e6} ms"
            raise TopicMapError(msg)
        for key in ("image_width", "image_height"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                msg = f"{key} must be a positive number of pixels, got {value}"
                raise TopicMapError(msg)
        if self.cell_id is not None and (not self.cell_id or "/" in self.cell_id):
            msg = f"cell_id {self.cell_id!r} must be a non-empty name without '/'"
            raise TopicMapError(msg)
        object.__setattr__(self, "_by_role", by_role)
        object.__setattr__(self, "_by_topic", by_topic)

    def binding(self, role: str) -> RoleBinding | None:
        """The binding of ``role``, or None when this cell does not log it."""
        return self._by_role.get(role)

    def role_of(self, topic: str) -> RoleBinding | None:
        """The binding whose topic is ``topic``, or None for a topic outside the contract."""
        return self._by_topic.get(topic)

    @property
    def topics(self) -> tuple[str, ...]:
        return tuple(b.topic for b in self.bindings)


def parse_topic_map(data: dict[str, Any], *, where: str) -> TopicMap:
    """Build a `TopicMap` from parsed TOML; ``where`` names the file in errors."""
    unknown = set(data) - _TOP_KEYS
    if unknown:
        msg = f"{where}: unknown key {sorted(unknown)[0]!r}; known keys: {', '.join(sorted(_TOP_KEYS))}"
        raise TopicMapError(msg)
    roles = data.get("roles")
    if not isinstance(roles, dict):
        msg = f"{where}: missing [roles.<role>] tables; roles: {', '.join(ROLES)}"
        raise TopicMapError(msg)
    bindings = []
    for role, table in roles.items():
        if role not in ROLES:
            msg = f"{where}: unknown key 'roles.{role}'; roles: {', '.join(ROLES)}"
            raise TopicMapError(msg)
        if not isinstance(table, dict) or "topic" not in table:
            msg = f'{where}: roles.{role} needs a topic, e.g. topic = "/camera/color/image_raw"'
            raise TopicMapError(msg)
        bad = set(table) - _ROLE_KEYS
        if bad:
            msg = f"{where}: unknown key 'roles.{role}.{sorted(bad)[0]}'; known keys: topic, encoding"
            raise TopicMapError(msg)
        try:
            bindings.append(RoleBinding(role, str(table["topic"]), table.get("encoding")))
        except TopicMapError as err:
            raise TopicMapError(f"{where}: {err}") from err
    try:
        return TopicMap(
            name=str(data.get("name", Path(where).stem)),
            bindings=tuple(bindings),
            cell_id=data.get("cell_id"),
            association_tolerance_ns=round(float(data.get("association_tolerance_ms", 5.0)) * 1e6),
            image_width=data.get("image_width"),
            image_height=data.get("image_height"),
        )
    except (TopicMapError, TypeError, ValueError) as err:
        raise TopicMapError(f"{where}: {err}") from err


def load_topic_map(path: Path | str) -> TopicMap:
    """Read a topic map TOML file."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as err:
        msg = f"{path}: cannot read the topic map ({err.strerror})"
        raise TopicMapError(msg) from err
    except tomllib.TOMLDecodeError as err:
        msg = f"{path}: not valid TOML: {err}"
        raise TopicMapError(msg) from err
    return parse_topic_map(data, where=str(path))


def default_topic_map() -> TopicMap:
    """The topic map of the synthetic cell, shipped with pickeval."""
    entry = files("pickeval.ingest") / "topic_maps" / f"{DEFAULT_MAP_NAME}.toml"
    return parse_topic_map(tomllib.loads(entry.read_text()), where=f"{DEFAULT_MAP_NAME}.toml")
