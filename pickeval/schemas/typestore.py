"""Rosbags typestores for ROS 1 and ROS 2 with the ``pickeval_msgs`` definitions registered.

The ``.msg`` files beside this module are the one source of truth; both stores are built from them.
"""

from __future__ import annotations

from functools import cache
from importlib.resources import files
from typing import TYPE_CHECKING

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

PACKAGE = "pickeval_msgs"
ROS1_STORE = Stores.ROS1_NOETIC
ROS2_STORE = Stores.ROS2_HUMBLE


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
    types = {}
    for name, text in msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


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


def typestore_for(ros_version: int) -> Typestore:
    if ros_version == 1:
        return ros1_typestore()
    if ros_version == 2:
        return ros2_typestore()
    msg = f"ros_version must be 1 or 2, got {ros_version!r}"
    raise ValueError(msg)
