"""One API over ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage) and MCAP files of any profile.

```
with open_log(path) as src:
    for msg in src.messages(["/picking/attempt"]):
        ...
    src.losses  # everything that could not be read, with offsets where known
```

Nothing is lost silently: what was read is compared with the counts of the file's own metadata
(metadata.yaml, MCAP summary, ROS 1 chunk index) and every difference, damaged chunk, truncated tail or
undecodable message is a :class:`ReadLoss`.
"""

from __future__ import annotations

import heapq
import json
import shutil
import tempfile
from collections import Counter
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path
from typing import TYPE_CHECKING, Any

import zstandard

from pickeval.ingest.bagdir import BagMetadata, MetadataError, compare_files, read_metadata
from pickeval.ingest.formats import DetectedLog, FormatError, detect, mcap_profile
from pickeval.ingest.formats import find_logs as find_logs
from pickeval.ingest.mcap_stream import McapStreamPart
from pickeval.ingest.msgtypes import TypeResolver
from pickeval.ingest.raw import CODEC_CDR, CODEC_JSON, CODEC_ROS1, ReadLoss, StoragePart
from pickeval.ingest.ros1_stream import CorruptRecord, Ros1ScanPart
from pickeval.ingest.rosbags_stream import RosbagsPart

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from types import TracebackType

    from rosbags.typesys.store import Typestore

__all__ = [
    "LogMessage",
    "LogReadError",
    "LogSource",
    "ReadLoss",
    "TopicInfo",
    "find_logs",
    "open_log",
]


class LogReadError(Exception):
    """A log that cannot be read at all; ``str(err)`` is ``"<path>: <reason>"``."""

    def __init__(self, path: Path, reason: str) -> None:
        super().__init__(f"{path}: {reason}")
        self.path = path
        self.reason = reason


@dataclass(frozen=True, slots=True)
class LogMessage:
    topic: str
    msgtype: str  # normalised ROS 2 style name, e.g. "sensor_msgs/msg/Image"
    log_time_ns: int
    message: Any  # rosbags dataclass for ROS data; dict for json; bytes when it cannot be decoded
    offset: int | None  # byte offset of the message's chunk or record in its file, if known


@dataclass(frozen=True)
class TopicInfo:
    topic: str
    msgtype: str
    expected_count: int | None  # from the file's metadata/summary/index; None if it has none
    encoding: str = "cdr"  # the file's message encoding: cdr, ros1, json, protobuf, ...
    undecoded_reason: str | None = None  # set when messages are handed on as raw bytes, and why


# Bags whose rosbags reader refuses them for one of these reasons are not damaged, only foreign.
_ROS1_FATAL = ("seems to be empty", "magic is invalid", "version", "encryption")


def _ros1_part(path: Path) -> StoragePart:
    try:
        return RosbagsPart(path)
    except Exception as err:
        if any(text in str(err) for text in _ROS1_FATAL):
            raise LogReadError(path, f"cannot be read as a ROS 1 bag: {err}") from err
        refusal = str(err)
    try:
        part = Ros1ScanPart(path)
    except (CorruptRecord, OSError) as err:
        raise LogReadError(path, f"ROS 1 bag cannot be read ({refusal}); scanning it failed: {err}") from err
    if not any(loss.kind in ("truncated", "unindexed") for loss in part.losses):
        part.losses.append(
            ReadLoss("metadata", f"bag index unusable ({refusal}); read by scanning", file=path)
        )
    return part


def _mcap_part(path: Path, *, message_compression: bool) -> StoragePart:
    if mcap_profile(path) == "ros2":
        try:
            return RosbagsPart(path, message_compression=message_compression)
        except Exception:  # rosbags needs an intact summary; the stream reader does not
            pass
    return McapStreamPart(path, message_compression=message_compression)


def _open_storage(path: Path, *, message_compression: bool = False) -> StoragePart:
    """Open one storage file with the best reader for it; raises on a file nothing can read."""
    if path.suffix == ".bag":
        return _ros1_part(path)
    if path.suffix == ".mcap":
        return _mcap_part(path, message_compression=message_compression)
    try:
        return RosbagsPart(path, message_compression=message_compression)
    except Exception as err:
        raise LogReadError(path, f"sqlite3 storage cannot be read: {err}") from err


class LogSource:
    """An opened log. Use as a context manager; see :func:`open_log`."""

    def __init__(
        self,
        path: Path,
        fmt: str,
        parts: list[StoragePart],
        *,
        storage_files: list[Path],
        losses: list[ReadLoss],
        metadata: BagMetadata | None = None,
        workdir: Path | None = None,
    ) -> None:
        self.path = path
        self.format = fmt
        self.storage_files = storage_files
        self.losses = losses
        self._parts = parts
        self._workdir = workdir
        self._read: dict[str, int] | None = None
        for part in parts:
            self._extend_losses(part.losses)
        names = {p.compression for p in parts if p.compression}
        if metadata is not None and metadata.compression_mode:
            names.add(f"{metadata.compression_format or 'zstd'} ({metadata.compression_mode})")
        self.compression: str | None = ",".join(sorted(names)) or None
        starts = [p.start_ns for p in parts if p.start_ns is not None]
        ends = [p.end_ns for p in parts if p.end_ns is not None]
        self.start_ns: int | None = min(starts) if starts else (metadata.start_ns if metadata else None)
        self.end_ns: int | None = max(ends) if ends else (metadata.end_ns if metadata else None)
        self._resolvers = {CODEC_ROS1: TypeResolver(1), CODEC_CDR: TypeResolver(2)}
        self.count_source = self._count_source(metadata)
        self.topics: dict[str, TopicInfo] = self._topics(metadata)

    def _count_source(self, metadata: BagMetadata | None) -> str | None:
        if metadata is not None:
            return "metadata.yaml"
        if self.format == "ros1":
            return "bag index"
        if all(c.expected_count is not None for p in self._parts for c in p.channels):
            return "sqlite3 messages table" if self.format == "ros2-sqlite3" else "mcap summary"
        return None

    def _topics(self, metadata: BagMetadata | None) -> dict[str, TopicInfo]:
        types: dict[str, str] = {}
        encodings: dict[str, str] = {}
        self._codecs: dict[str, str] = {}
        counts: dict[str, int | None] = {}
        reasons: dict[str, str] = {}
        for part in self._parts:
            for channel in part.channels:
                types.setdefault(channel.topic, channel.msgtype)
                encodings.setdefault(channel.topic, channel.encoding)
                self._codecs.setdefault(channel.topic, channel.codec)
                previous = counts.get(channel.topic, 0)
                counts[channel.topic] = (
                    None
                    if previous is None or channel.expected_count is None
                    else previous + channel.expected_count
                )
                resolver = self._resolvers.get(channel.codec)
                if resolver is not None:
                    resolver.add_definition(channel.msgtype, channel.definition)
                elif channel.codec != CODEC_JSON:
                    reasons.setdefault(channel.topic, f"no decoder for message encoding {channel.encoding!r}")
        for part in self._parts:
            for channel in part.channels:
                resolver = self._resolvers.get(channel.codec)
                if resolver is not None and (reason := resolver.resolve(channel.msgtype)):
                    reasons.setdefault(channel.topic, reason)
        if metadata is not None:
            for topic, (msgtype, count) in metadata.topics.items():
                stored = counts.get(topic)
                if stored is not None and stored != count:
                    self._extend_losses(
                        [
                            ReadLoss(
                                "metadata",
                                f"metadata.yaml counts {count} messages on {topic}, the storage files' "
                                f"own summaries {stored}",
                                topic=topic,
                            )
                        ]
                    )
                types.setdefault(topic, msgtype)
                encodings.setdefault(topic, "cdr")
                counts[topic] = count
        return {
            topic: TopicInfo(topic, types[topic], counts.get(topic), encodings[topic], reasons.get(topic))
            for topic in sorted(types)
        }

    def typestore_for(self, topic: str) -> Typestore | None:
        """The typestore holding ``topic``'s type definition; None when its messages are not ROS data."""
        info = self.topics[topic]
        codec = self._codecs.get(topic, CODEC_CDR)  # topics only in metadata.yaml are ROS 2 data
        if info.undecoded_reason or codec not in self._resolvers:
            return None
        return self._resolvers[codec].store

    def _extend_losses(self, new: list[ReadLoss]) -> None:
        for loss in new:
            if loss not in self.losses:
                self.losses.append(loss)

    def messages(
        self,
        topics: Collection[str] | None = None,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        decode: bool = True,
    ) -> Iterator[LogMessage]:
        """Messages in log-time order, ``start_ns <= log time < end_ns``; all topics if ``topics`` is None.

        With ``decode=False`` the payloads stay bytes (counting, copying). A full iteration (no filters)
        compares the counts read with the file's own and records each difference in :attr:`losses`.
        """
        wanted = set(topics) if topics is not None else None
        full = wanted is None and start_ns is None and end_ns is None
        counts: Counter[str] = Counter()
        found: list[ReadLoss] = []
        streams = [part.raw_messages(wanted, start_ns, end_ns, found) for part in self._parts]
        try:
            for raw in heapq.merge(*streams, key=attrgetter("log_time_ns")):
                counts[raw.topic] += 1
                info = self.topics.get(raw.topic)
                resolver = self._resolvers.get(raw.codec)
                if not decode or (info is not None and info.undecoded_reason):
                    message: Any = bytes(raw.data)
                else:
                    try:
                        if resolver is not None:
                            message = resolver.decode(raw.data, raw.msgtype, raw.codec)
                        elif raw.codec == CODEC_JSON:
                            message = json.loads(bytes(raw.data))
                        else:
                            message = bytes(raw.data)
                    except Exception as err:  # one bad payload must not end the read
                        found.append(
                            ReadLoss(
                                "undecodable",
                                f"{raw.msgtype} message at {raw.log_time_ns} ns does not deserialise: {err}",
                                offset=raw.offset,
                                messages_lost=1,
                                topic=raw.topic,
                            )
                        )
                        continue
                yield LogMessage(raw.topic, raw.msgtype, raw.log_time_ns, message, raw.offset)
            if full:
                self._read = dict(counts)
                self._check_counts(self._read)
        finally:
            self._extend_losses(found)

    def _check_counts(self, read: dict[str, int]) -> None:
        mismatches = []
        for topic, info in self.topics.items():
            got = read.get(topic, 0)
            if info.expected_count is None or got == info.expected_count:
                continue
            if got < info.expected_count:
                reason = (
                    f"{topic}: read {got} of the {info.expected_count} messages the {self.count_source} lists"
                )
                lost: int | None = info.expected_count - got
            else:
                reason = (
                    f"{topic}: read {got} messages, the {self.count_source} lists only {info.expected_count}"
                )
                lost = 0
            mismatches.append(ReadLoss("count_mismatch", reason, messages_lost=lost, topic=topic))
        self._extend_losses(mismatches)

    def read_counts(self) -> dict[str, int]:
        """Messages actually read per topic; runs an undecoded counting pass if none was made yet."""
        if self._read is None:
            for _ in self.messages(decode=False):
                pass
        assert self._read is not None
        return dict(self._read)

    @property
    def message_count(self) -> int | None:
        """Total of the expected counts, None if some topic has none."""
        counts = [t.expected_count for t in self.topics.values()]
        return None if any(c is None for c in counts) else sum(c for c in counts if c is not None)

    def close(self) -> None:
        for part in self._parts:
            part.close()
        self._parts = []
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def __enter__(self) -> LogSource:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _decompress_file(path: Path, workdir: Path) -> Path:
    """A file-compressed split (``x.mcap.zstd``) decompressed into ``workdir``."""
    target = workdir / path.name.removesuffix(".zstd")
    with path.open("rb") as src, target.open("wb") as dst:
        zstandard.ZstdDecompressor().copy_stream(src, dst)
    return target


def _open_directory(detected: DetectedLog) -> LogSource:
    path = detected.path
    losses: list[ReadLoss] = []
    metadata: BagMetadata | None = None
    if detected.metadata_file is not None:
        try:
            metadata = read_metadata(detected.metadata_file)
        except MetadataError as err:
            losses.append(
                ReadLoss(
                    "metadata", f"{err}; the storage files are read without it", file=detected.metadata_file
                )
            )
    files = detected.storage_files
    if metadata is not None:
        losses += compare_files(path, metadata, files)
    if not files:
        raise LogReadError(path, "bag directory holds no .db3 or .mcap storage files")
    workdir: Path | None = None
    parts: list[StoragePart] = []
    message_compression = metadata is not None and metadata.compression_mode == "message"
    try:
        for file in files:
            storage = file
            if file.name.endswith(".zstd"):
                workdir = workdir or Path(tempfile.mkdtemp(prefix="pickeval-bag-"))
                storage = _decompress_file(file, workdir)
            try:
                parts.append(_open_storage(storage, message_compression=message_compression))
            except LogReadError as err:
                losses.append(
                    ReadLoss(
                        "unreadable_file", err.reason, messages_lost=_file_count(metadata, file), file=file
                    )
                )
    except OSError as err:
        raise LogReadError(path, f"cannot read storage file: {err}") from err
    if not parts:
        reasons = "; ".join(f"{loss.file.name if loss.file else ''}: {loss.reason}" for loss in losses)
        raise LogReadError(path, f"no storage file of the bag can be read ({reasons})")
    kinds = {"mcap" if ".mcap" in p.suffixes else "sqlite3" for p in files}
    fmt = "ros2-mcap" if kinds == {"mcap"} else "ros2-sqlite3" if kinds == {"sqlite3"} else "ros2-mixed"
    return LogSource(path, fmt, parts, storage_files=files, losses=losses, metadata=metadata, workdir=workdir)


def _file_count(metadata: BagMetadata | None, file: Path) -> int | None:
    return metadata.file_counts.get(file.name) if metadata else None


def open_log(path: Path) -> LogSource:
    """Open any supported log; raises :class:`LogReadError` (one line: path and reason) if unreadable."""
    path = Path(path)
    try:
        detected = detect(path)
    except FormatError as err:
        raise LogReadError(path, str(err)) from err
    if detected.container == "ros2-dir":
        return _open_directory(detected)
    try:
        part = _open_storage(path)
    except OSError as err:
        raise LogReadError(path, f"cannot be read: {err.strerror or err}") from err
    if detected.container == "ros1":
        fmt = "ros1"
    elif detected.container == "sqlite3":
        fmt = "ros2-sqlite3"
    else:
        fmt = "ros2-mcap" if mcap_profile(path) == "ros2" else "mcap"
    if not part.channels and any(loss.kind in ("truncated", "unreadable_file") for loss in part.losses):
        reasons = "; ".join(loss.reason for loss in part.losses)
        raise LogReadError(path, f"nothing could be recovered: {reasons}")
    return LogSource(path, fmt, [part], storage_files=[path], losses=[])
