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

from dataclasses import dataclass, field, fields
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, get_args

from pickeval.config import Range, check_fields, dumps_toml, load_config, loads_config, read_toml
from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Mapping

COLOR, DEPTH, CAMERA_INFO, INSTANCES = "color", "depth", "camera_info", "instances"
SEGMENTS, CANDIDATES, ATTEMPT, OUTCOME, SIM_TRUTH, CANDIDATE_TRUTH = (
    "segments",
    "candidates",
    "attempt",
    "outcome",
    "sim_truth",
    "candidate_truth",
)

IMAGE_ROLES: tuple[str, ...] = (COLOR, DEPTH, INSTANCES)
SCENE_ROLES: tuple[str, ...] = (COLOR, DEPTH, CAMERA_INFO, INSTANCES, SEGMENTS, CANDIDATES)
"""Roles whose messages carry the capture stamp of their scene in ``header.stamp``."""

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
    CANDIDATE_TRUTH: "pickeval_msgs/msg/CandidateTruth",
}
ROLES: tuple[str, ...] = tuple(_MSGTYPES)

DEFAULT_MAP_NAME = "synthetic-cell"
MAX_ASSOCIATION_TOLERANCE_MS = 60_000
"""Images of one capture a minute apart are not one capture: a larger tolerance is a units mistake."""

ColorEncoding = Literal["rgb8", "bgr8", "jpeg", "png"]  # sensor_msgs/Image, or CompressedImage
DepthEncoding = Literal["16UC1", "32FC1"]  # millimetres, or metres
InstancesEncoding = Literal["16UC1", "32SC1"]


# --- the file: one table per role -------------------------------------------------------------------


@dataclass(frozen=True)
class TopicRole:
    """A role whose messages have one fixed type: only the topic is configurable."""

    topic: str


@dataclass(frozen=True)
class ColorRole:
    topic: str
    encoding: ColorEncoding


@dataclass(frozen=True)
class DepthRole:
    topic: str
    encoding: DepthEncoding


@dataclass(frozen=True)
class InstancesRole:
    topic: str
    encoding: InstancesEncoding


@dataclass(frozen=True)
class RoleTables:
    """The ``[roles.<role>]`` tables of a topic map file, one field per role of `ROLES` (a test keeps
    them equal); a role left out is not logged by the cell."""

    color: ColorRole | None = None
    depth: DepthRole | None = None
    instances: InstancesRole | None = None
    camera_info: TopicRole | None = None
    segments: TopicRole | None = None
    candidates: TopicRole | None = None
    attempt: TopicRole | None = None
    outcome: TopicRole | None = None
    sim_truth: TopicRole | None = None
    candidate_truth: TopicRole | None = None


Pixels = Annotated[int, Range(1, 16384)]


@dataclass(frozen=True)
class TopicMapFile:
    """A topic map as its TOML file holds it; `to_topic_map` resolves it into the map ingest uses."""

    roles: RoleTables
    name: str | None = None  # default: the file's stem
    cell_id: str | None = None  # overrides the cell id found in the messages
    association_tolerance_ms: Annotated[float, Range(0, MAX_ASSOCIATION_TOLERANCE_MS)] = 5.0
    image_width: Pixels | None = None  # images of another size go to quarantine
    image_height: Pixels | None = None

    def __post_init__(self) -> None:
        check_fields(self)

    def to_topic_map(self, *, default_name: str) -> TopicMap:
        bindings = []
        for f in fields(RoleTables):
            table = getattr(self.roles, f.name)
            if table is not None:
                bindings.append(RoleBinding(f.name, table.topic, getattr(table, "encoding", None)))
        return TopicMap(
            name=self.name if self.name is not None else default_name,
            bindings=tuple(bindings),
            cell_id=self.cell_id,
            association_tolerance_ns=round(self.association_tolerance_ms * 1_000_000),
            image_width=self.image_width,
            image_height=self.image_height,
        )

    @classmethod
    def from_topic_map(cls, tmap: TopicMap) -> TopicMapFile:
        roles = {
            b.role: {"topic": b.topic} | ({"encoding": b.encoding} if b.encoding is not None else {})
            for b in tmap.bindings
        }
        data: dict[str, object] = {
            "roles": roles,
            "name": tmap.name,
            "cell_id": tmap.cell_id,
            "association_tolerance_ms": tmap.association_tolerance_ns / 1_000_000,
            "image_width": tmap.image_width,
            "image_height": tmap.image_height,
        }
        return load_config(cls, data, origin=f"topic map {tmap.name!r}")


ENCODINGS: dict[str, tuple[str, ...]] = {
    COLOR: get_args(ColorEncoding),
    DEPTH: get_args(DepthEncoding),
    INSTANCES: get_args(InstancesEncoding),
}
"""Allowed encodings per image role; the other roles have none."""


# --- the map ingest uses ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RoleBinding:
    """One role of the log contract bound to a topic of the log."""

    role: str
    topic: str
    encoding: str | None = None

    def __post_init__(self) -> None:
        check_fields(self)
        if self.role not in ROLES:
            msg = f"unknown role {self.role!r}; roles: {', '.join(ROLES)}"
            raise ConfigError(msg)
        if not self.topic.startswith("/"):
            msg = f"roles.{self.role}.topic must be an absolute topic name such as '/camera/...'"
            raise ConfigError(msg)
        allowed = ENCODINGS.get(self.role)
        if allowed is None and self.encoding is not None:
            msg = f"roles.{self.role} takes no encoding (got {self.encoding!r}); remove the key"
            raise ConfigError(msg)
        if allowed is not None and self.encoding not in allowed:
            msg = f"roles.{self.role}.encoding must be one of {', '.join(allowed)}, got {self.encoding!r}"
            raise ConfigError(msg)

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
        check_fields(self)
        if not self.bindings:
            msg = f"topic map {self.name!r} binds no role; add at least one [roles.<role>] table"
            raise ConfigError(msg)
        by_role: dict[str, RoleBinding] = {}
        by_topic: dict[str, RoleBinding] = {}
        for binding in self.bindings:
            if binding.role in by_role:
                msg = f"topic map {self.name!r} binds role {binding.role!r} twice"
                raise ConfigError(msg)
            if binding.topic in by_topic:
                other = by_topic[binding.topic].role
                msg = f"topic {binding.topic!r} is bound to both {other!r} and {binding.role!r}; bind it once"
                raise ConfigError(msg)
            by_role[binding.role] = binding
            by_topic[binding.topic] = binding
        if not 0 <= self.association_tolerance_ns <= MAX_ASSOCIATION_TOLERANCE_MS * 1_000_000:
            msg = (
                f"association_tolerance_ms must be >= 0 and <= {MAX_ASSOCIATION_TOLERANCE_MS}, "
                f"got {self.association_tolerance_ns / 1e6} ms"
            )
            raise ConfigError(msg)
        for key in ("image_width", "image_height"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                msg = f"{key} must be a positive number of pixels, got {value}"
                raise ConfigError(msg)
        if self.cell_id is not None and (not self.cell_id or "/" in self.cell_id):
            msg = f"cell_id {self.cell_id!r} must be a non-empty name without '/'"
            raise ConfigError(msg)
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


def parse_topic_map(data: Mapping[str, object], *, where: str) -> TopicMap:
    """Build a `TopicMap` from parsed TOML; ``where`` names the file in errors."""
    spec = load_config(TopicMapFile, data, origin=where)
    try:
        return spec.to_topic_map(default_name=Path(where).stem)
    except ConfigError as err:
        raise ConfigError(f"{where}: {err}") from err


def load_topic_map(path: Path | str) -> TopicMap:
    """Read a topic map TOML file."""
    return parse_topic_map(read_toml(path, what="topic map"), where=str(path))


def dumps_topic_map(tmap: TopicMap) -> str:
    """The TOML text of a topic map; `load_topic_map` reads it back equal."""
    return dumps_toml(TopicMapFile.from_topic_map(tmap))


def default_topic_map() -> TopicMap:
    """The topic map of the synthetic cell, shipped with pickeval."""
    entry = files("pickeval.ingest") / "topic_maps" / f"{DEFAULT_MAP_NAME}.toml"
    where = f"{DEFAULT_MAP_NAME}.toml"
    spec = loads_config(TopicMapFile, entry.read_text(encoding="utf-8"), origin=where)
    return spec.to_topic_map(default_name=DEFAULT_MAP_NAME)
