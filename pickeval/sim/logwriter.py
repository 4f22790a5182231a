"""Write a cell's scenes as real logs through rosbags' writers.

Formats: ``ros2-mcap`` (rosbag2 with MCAP storage, zstd-compressed chunks), ``ros2-sqlite3`` and ``ros1``
(lz4 chunks). A cell's log is one recording named ``<cell_id>_<start stamp>`` under ``<out>/<cell_id>/``,
split at ``split_size_mb`` the way the ROS recorders split: ROS 1 into ``<name>_<k>.bag`` files, ROS 2
into storage files ``<name>_<k>.mcap``/``.db3`` of one bag directory.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

from pickeval.errors import SimError
from pickeval.schemas.formats import WRITABLE_FORMATS, LogFormat
from pickeval.schemas.typestore import ros1_typestore, ros2_typestore
from pickeval.sim.bag_splits import adopt_split, merged_metadata, write_metadata
from pickeval.sim.cell import NS, Scene
from pickeval.sim.messages import TOPIC_TYPES, MessageFactory, Record, logged_topics

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable
    from pathlib import Path

    from pickeval.sim.config import CellConfig

FORMATS = WRITABLE_FORMATS


class LogWriterError(SimError):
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

    def __init__(self, path: Path, fmt: str, cell_id: str, topics: dict[str, str]) -> None:
        self.path = path
        self.ros1 = fmt == LogFormat.ROS1
        self.store = ros1_typestore() if self.ros1 else ros2_typestore()
        self.writer: Any
        if self.ros1:
            self.writer = Ros1Writer(path)
            self.writer.set_compression(Ros1Writer.CompressionFormat.LZ4)
        else:
            plugin = StoragePlugin.MCAP if fmt == LogFormat.ROS2_MCAP else StoragePlugin.SQLITE3
            self.writer = Ros2Writer(path, version=9, storage_plugin=plugin)
            if fmt == LogFormat.ROS2_MCAP:
                self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
            self.writer.set_custom_data("pickeval.cell_id", cell_id)
        self.writer.open()
        self.connections = {
            topic: self.writer.add_connection(topic, msgtype, typestore=self.store)
            for topic, msgtype in topics.items()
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


def _log_name(cell_id: str, stamp_ns: int) -> str:
    stamp = datetime.fromtimestamp(stamp_ns / NS, tz=UTC).strftime("%Y%m%dT%H%M%S")
    return f"{cell_id}_{stamp}"


class _SplitLog:
    """One recording of a cell, split at a size limit like ``rosbag record --split`` / ``--max-bag-size``.

    ROS 1: files ``<name>_0.bag``, ``<name>_1.bag``, ... ROS 2: a bag directory ``<name>/`` holding
    ``<name>_0.mcap`` (or ``.db3``), ... and one metadata.yaml listing them all.
    """

    def __init__(self, folder: Path, name: str, fmt: str, cell_id: str, topics: dict[str, str]) -> None:
        self.fmt, self.cell_id, self.name, self.topics = fmt, cell_id, name, topics
        self.ros1 = fmt == LogFormat.ROS1
        self.root = folder if self.ros1 else folder / name
        if (folder / name).exists() or (folder / f"{name}_0.bag").exists():
            msg = f"{folder / name} exists already; choose an empty --out folder"
            raise LogWriterError(msg)
        if not self.ros1:
            self.root.mkdir(parents=True)
        self.splits: list[Path] = []
        self.parts: list[dict[str, Any]] = []
        self.current: _Bag | None = None
        self.bytes = 0

    def open_split(self) -> _Bag:
        index = len(self.splits)
        path = self.root / (f"{self.name}_{index}.bag" if self.ros1 else f".split-{index}")
        self.splits.append(path)
        self.current = _Bag(path, self.fmt, self.cell_id, self.topics)
        return self.current

    def close_split(self) -> None:
        if self.current is None:
            return
        self.current.close()
        self.bytes += self.current.bytes
        if not self.ros1:
            self.parts.append(
                adopt_split(self.current.path, self.root, name=f"{self.name}_{len(self.parts)}")
            )
        self.current = None

    def finish(self) -> list[Path]:
        self.close_split()
        if self.ros1:
            return list(self.splits)
        write_metadata(self.root, merged_metadata(self.parts))
        return [self.root]


def write_cell_log(
    scenes: Iterable[Scene],
    out: Path,
    *,
    config: CellConfig,
    fmt: str = LogFormat.ROS2_MCAP,
    split_size_mb: float = 512.0,
    on_scene: Callable[[Scene], None] | None = None,
) -> WrittenLog:
    """Write ``scenes`` of one cell under ``out/<cell_id>/``; returns the log's paths and message counts.

    A new split starts between scenes once the current one holds ``split_size_mb``, so a scene, its
    attempt and its outcome always share a storage file.
    """
    if fmt not in FORMATS:
        msg = f"unknown log format {fmt!r}; formats: {', '.join(FORMATS)}"
        raise LogWriterError(msg)
    if split_size_mb <= 0:
        msg = f"split_size_mb must be positive, got {split_size_mb}"
        raise LogWriterError(msg)
    folder = out / config.cell_id
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        msg = f"{folder}: cannot create the log folder ({err.strerror or err}); pass a writable --out"
        raise LogWriterError(msg) from err
    result = WrittenLog(cell_id=config.cell_id)
    log: _SplitLog | None = None
    factory: MessageFactory | None = None
    limit = int(split_size_mb * 1024 * 1024)

    def write(bag: _Bag, record: Record) -> None:
        bag.write(record)
        result.messages[record.topic] = result.messages.get(record.topic, 0) + 1

    try:
        for scene in scenes:
            if log is None:
                name = _log_name(config.cell_id, scene.stamp_ns)
                log = _SplitLog(folder, name, fmt, config.cell_id, logged_topics(config))
            if log.current is not None and log.current.bytes >= limit:
                log.close_split()
            bag = log.current
            if bag is None:
                bag = log.open_split()
                factory = MessageFactory(bag.store, ros_version=1 if bag.ros1 else 2, config=config)
                write(bag, factory.static_transforms(scene.stamp_ns))  # latched: repeated in every split
            if factory is None:
                msg = "internal error: a split without a message factory"
                raise LogWriterError(msg)
            for record in factory.scene_records(scene):
                write(bag, record)
            if on_scene is not None:
                on_scene(scene)
    finally:
        if log is not None:
            result.paths = log.finish()
            result.bytes_written = log.bytes
    return result
