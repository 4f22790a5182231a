"""Rosbags typestores for ROS 1 and ROS 2 with the ``pickeval_msgs`` definitions registered.

The ``.msg`` files beside this module are the one source of truth; both stores are built from them.
Fields appended to a type after its first release are listed in `ADDED_FIELDS`, so a log that embeds
no definitions (rosbag2 before Iron records none) can still be read when an older recorder wrote it
(`earlier_typestore`).
"""

from __future__ import annotations

from functools import cache
from importlib.resources import files
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.typesys.store import Typestore

PACKAGE = "pickeval_msgs"
ROS1_STORE = Stores.ROS1_NOETIC
ROS2_STORE = Stores.ROS2_HUMBLE

ADDED_FIELDS: dict[str, tuple[tuple[str, ...], ...]] = {
    f"{PACKAGE}/msg/PickAttempt": (
        ("tote_id",),  # lake format 3
        ("propensity", "policy_epsilon", "policy_temperature"),  # lake format 4
    ),
    f"{PACKAGE}/msg/SimTruth": (
        # lake format 2: the target's hidden properties
        (
            "target_class",
            "porosity",
            "wrap",
            "mass",
            "nominal_mass",
            "com_x",
            "com_y",
            "com_pick_distance",
            "compliance",
            "fragility",
            "fill",
            "p_success_benign",
        ),
        ("p_rider",),  # lake format 3
    ),
}
"""Type -> the groups of fields appended to it since its first release, one group per revision (always
at the end, oldest first)."""

EARLIER_REVISIONS = max(len(groups) for groups in ADDED_FIELDS.values())
"""How many earlier revisions `earlier_typestore` can build."""


def msg_definitions() -> dict[str, str]:
    """``{"pickeval_msgs/msg/Name": text}`` for every ``.msg`` file shipped with pickeval."""
    folder = files("pickeval.schemas") / "msg"
    defs = {}
    for entry in sorted(folder.iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".msg"):
            defs[f"{PACKAGE}/msg/{entry.name.removesuffix('.msg')}"] = entry.read_text()
    return defs


def register_pickeval_types(store: Typestore) -> Typestore:
    """Register all ``pickeval_msgs`` types into ``store`` and return it."""
    store.register(_pickeval_types())
    return store


def _pickeval_types(*, revisions_back: int = 0) -> Typesdict:
    """The ``pickeval_msgs`` types, each without its last ``revisions_back`` groups of added fields
    (without all of them where it has fewer)."""
    types: Typesdict = {}
    for name, text in msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    if revisions_back:
        for name, groups in ADDED_FIELDS.items():
            dropped = {field for group in groups[-revisions_back:] for field in group}
            consts, fields = types[name]
            types[name] = (consts, [f for f in fields if f[0] not in dropped])
    return types


@cache
def ros2_typestore() -> Typestore:
    """A ROS 2 (Humble) typestore with ``pickeval_msgs``."""
    return register_pickeval_types(get_typestore(ROS2_STORE))


# rosbags' Noetic store lacks tf2_msgs; cells log /tf, so it is added with its ROS 1 definition.
_TF2_MESSAGE_ROS1 = "geometry_msgs/TransformStamped[] transforms\n"


@cache
def ros1_typestore() -> Typestore:
    """A ROS 1 (Noetic) typestore with ``pickeval_msgs`` and ``tf2_msgs/msg/TFMessage``."""
    store = register_pickeval_types(get_typestore(ROS1_STORE))
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(get_types_from_msg(_TF2_MESSAGE_ROS1, "tf2_msgs/msg/TFMessage"))
    return store


@cache
def earlier_typestore(ros_version: int, revisions_back: int = 1) -> Typestore:
    """A store whose `ADDED_FIELDS` types lack their last ``revisions_back`` groups of added fields:
    how a recorder that many revisions older wrote them (1 .. `EARLIER_REVISIONS`).

    Only for payloads that the current definition cannot read in a log without embedded definitions;
    the absent fields then read as nulls downstream (see `pickeval.ingest.picks`).
    """
    if not 1 <= revisions_back <= EARLIER_REVISIONS:
        msg = f"revisions_back must be 1 .. {EARLIER_REVISIONS}, got {revisions_back!r}"
        raise ValueError(msg)
    store = get_typestore(ROS1_STORE if ros_version == 1 else ROS2_STORE)
    store.register(_pickeval_types(revisions_back=revisions_back))
    return store


def typestore_for(ros_version: int) -> Typestore:
    if ros_version == 1:
        return ros1_typestore()
    if ros_version == 2:
        return ros2_typestore()
    msg = f"ros_version must be 1 or 2, got {ros_version!r}"
    raise ValueError(msg)
