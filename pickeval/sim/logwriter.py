"""Write a cell's scenes as real logs through rosbags' writers.

Formats: ``ros2-mcap`` (rosbag2 with MCAP storage, zstd-compressed chunks), ``ros2-sqlite3`` and ``ros1``
(lz4 chunks). A cell's log is split into several bags once a bag exceeds ``split_size_mb``; splits
happen between scenes, so a scene, its attempt and its outcome always share a bag. Bags are named
``<cell_id>_<start stamp>_<k>`` under ``<out>/<cell_id>/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from pickeval.schemas.typestore import ros1_typestore, ros2_typestore
from pickeval.sim.cell import NS, Scene
from pickeval.sim.messages import TOPIC_TYPES, MessageFactory, Record

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable
    from pathlib import Path

    from pickeval.sim.config import CellConfig

FORMATS = ("ros2-mcap", "ros2-sqlite3", "ros1")


class LogWriterError(RuntimeError):
    """The log could not be written."""


@dataclass
class WrittenLog:
    """What a writer produced for one cell."""

    cell_id: str
    paths: list[Path] = field(default_factory=list)
    messages: dict[str, int] = field(default_factory=dict)
    bytes_written: int = 0


class _Bag:
    """One open bag of either ROS version, with a connection per topic."""

    def __init__(self, path: Path, fmt: str, cell_id: str) -> None:
        self.path = path
        self.ros1 = fmt == "ros1"
        self.store = ros1_typestore() if self.ros1 else ros2_typestore()
        self.writer: Any
        if self.ros1:
            self.writer = Ros1Writer(path)
            self.writer.set_compression(Ros1Writer.CompressionFormat.LZ4)
        else:
            plugin = StoragePlugin.MCAP if fmt == "ros2-mcap" else StoragePlugin.SQLITE3
            self.writer = Ros2Writer(path, version=9, storage_plugin=plugin)
            if fmt == "ros2-mcap":
                self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            self.writer.set_custom_data("pickeval.cell_id", cell_id)
        self.writer.open()
        self.connections = {
            topic: self.writer.add_connection(topic, msgtype, typestore=self.store)
            for topic, msgtype in TOPIC_TYPES.items()
        }
        self.serialize: Callable[[Any, str], Any] = (
            self.store.serialize_ros1 if self.ros1 else self.store.serialize_cdr
        )
        self.bytes = 0

    def write(self, record: Record) -> None:
        data = self.serialize(record.message, TOPIC_TYPES[record.topic])
        self.writer.write(self.connections[record.topic], record.log_time_ns, data)
        self.bytes += len(data)

    def close(self) -> None:
        self.writer.close()


def _bag_name(cell_id: str, stamp_ns: int, index: int, fmt: str) -> str:
    stamp = datetime.fromtimestamp(stamp_ns / NS, tz=UTC).strftime("%Y%m%dT%H%M%S")
    return f"{cell_id}_{stamp}_{index}" + (".bag" if fmt == "ros1" else "")


def write_cell_log(
    scenes: Iterable[Scene],
    out: Path,
    *,
    config: CellConfig,
    fmt: str = "ros2-mcap",
    split_size_mb: float = 512.0,
    on_scene: Callable[[Scene], None] | None = None,
) -> WrittenLog:
    """Write ``scenes`` of one cell under ``out/<cell_id>/``; returns the bags and message counts."""
    if fmt not in FORMATS:
        msg = f"unknown log format {fmt!r}; formats: {', '.join(FORMATS)}"
        raise LogWriterError(msg)
    if split_size_mb <= 0:
        msg = f"split_size_mb must be positive, got {split_size_mb}"
        raise LogWriterError(msg)
    folder = out / config.cell_id
    folder.mkdir(parents=True, exist_ok=True)
    result = WrittenLog(cell_id=config.cell_id)
    bag: _Bag | None = None
    factory: MessageFactory | None = None
    limit = int(split_size_mb * 1024 * 1024)
    try:
        for scene in scenes:
            if bag is not None and bag.bytes >= limit:
                bag.close()
                result.bytes_written += bag.bytes
                bag = None
            if bag is None:
                path = folder / _bag_name(config.cell_id, scene.stamp_ns, len(result.paths), fmt)
                if path.exists():
                    msg = f"{path} exists already; choose an empty --out folder"
                    raise LogWriterError(msg)
                bag = _Bag(path, fmt, config.cell_id)
                factory = MessageFactory(bag.store, ros_version=1 if bag.ros1 else 2, config=config)
                result.paths.append(path)
                static = factory.static_transforms(scene.stamp_ns)
                bag.write(static)
                result.messages[static.topic] = result.messages.get(static.topic, 0) + 1
            assert factory is not None
            for record in factory.scene_records(scene):
                bag.write(record)
                result.messages[record.topic] = result.messages.get(record.topic, 0) + 1
            if on_scene is not None:
                on_scene(scene)
    finally:
        if bag is not None:
            bag.close()
            result.bytes_written += bag.bytes
    return result
