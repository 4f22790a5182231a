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

import shutil
import tempfile
from pathlib import Path

import zstandard

from pickeval.errors import LogReadError
from pickeval.logs.bagdir import BagMetadata, MetadataError, compare_files, read_metadata
from pickeval.logs.bounds import DEFAULT_MAX_CHUNK_BYTES
from pickeval.logs.formats import DetectedLog, FormatError, LogSearch, detect, mcap_profile, search_logs
from pickeval.logs.formats import find_logs as find_logs
from pickeval.logs.mcap_stream import McapStreamPart
from pickeval.logs.raw import CorruptRecord, LossKind, ReadLoss, StoragePart
from pickeval.logs.ros1_stream import Ros1ScanPart, encryption_reason
from pickeval.logs.rosbags_stream import RosbagsPart
from pickeval.logs.source import LogMessage, LogSource, TopicInfo, UnreadableLogError
from pickeval.schemas.formats import LogFormat

__all__ = [
    "LogMessage",
    "LogReadError",
    "LogSearch",
    "LogSource",
    "ReadLoss",
    "TopicInfo",
    "UnreadableLogError",
    "find_logs",
    "open_log",
    "search_logs",
]


DEFAULT_MAX_SPLIT_BYTES = 64 << 30
"""The most bytes one file-compressed split may inflate to: 64 GiB (recorders split at a few GiB)."""
DISK_RESERVE_BYTES = 1 << 30
"""Free space a split's decompression leaves on the disk of its temporary folder: 1 GiB."""
_COPY_PIECE = 1 << 20


def _ros1_part(path: Path, max_chunk_bytes: int) -> StoragePart:
    # An encrypted bag is refused from its own header; a damaged one that rosbags refuses is scanned
    # record by record instead.
    encrypted = encryption_reason(path)
    if encrypted is not None:
        raise UnreadableLogError(path, f"cannot be read as a ROS 1 bag: {encrypted}")
    try:
        return RosbagsPart(path, max_chunk_bytes=max_chunk_bytes)
    except Exception as err:  # rosbags raises many types for a damaged bag: all lead to the scanner
        refusal = str(err)
    try:
        part = Ros1ScanPart(path, max_chunk_bytes)
    except (CorruptRecord, OSError) as err:
        raise UnreadableLogError(
            path, f"ROS 1 bag cannot be read ({refusal}); scanning it failed: {err}"
        ) from err
    if not any(loss.kind in (LossKind.TRUNCATED, LossKind.UNINDEXED) for loss in part.losses):
        part.losses.append(
            ReadLoss(LossKind.METADATA, f"bag index unusable ({refusal}); read by scanning", file=path)
        )
    return part


def _open_storage(
    path: Path, *, message_compression: bool = False, max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES
) -> StoragePart:
    """Open one storage file with the best reader for it; raises on a file nothing can read."""
    if path.suffix == ".bag":
        return _ros1_part(path, max_chunk_bytes)
    if path.suffix == ".mcap":
        # Every MCAP file, intact or not, goes through the bounded reader: rosbags' reader inflates a
        # chunk whole whatever it declares, and one bad chunk ends its read of the whole file.
        return McapStreamPart(path, message_compression=message_compression, max_chunk_bytes=max_chunk_bytes)
    try:
        return RosbagsPart(path, message_compression=message_compression, max_chunk_bytes=max_chunk_bytes)
    except Exception as err:
        raise UnreadableLogError(path, f"sqlite3 storage cannot be read: {err}") from err


def _decompress_file(path: Path, workdir: Path, limit: int) -> Path:
    """A file-compressed split (``x.mcap.zstd``) decompressed into ``workdir``, never past ``limit``
    bytes nor into the last :data:`DISK_RESERVE_BYTES` of free space: a few kilobytes of zstd must
    not fill the disk. Raises :class:`UnreadableLogError` (its partial output removed) beyond that."""
    target = workdir / path.name.removesuffix(".zstd")
    free = shutil.disk_usage(workdir).free - DISK_RESERVE_BYTES
    bound = min(limit, max(free, 0))
    written = 0
    try:
        with path.open("rb") as src, target.open("wb") as dst:
            reader = zstandard.ZstdDecompressor().stream_reader(src, read_across_frames=True)
            while piece := reader.read(_COPY_PIECE):
                written += len(piece)
                if written > bound:
                    why = (
                        f"the bound of {limit} bytes (max_split_bytes)"
                        if bound == limit
                        else f"the free disk space of {workdir} less a reserve of {DISK_RESERVE_BYTES} bytes"
                    )
                    raise UnreadableLogError(
                        path, f"file-compressed split inflates beyond {bound} bytes, {why}"
                    )
                dst.write(piece)
    except zstandard.ZstdError as err:
        target.unlink(missing_ok=True)
        raise UnreadableLogError(path, f"file-compressed split does not decompress: {err}") from err
    except BaseException:
        target.unlink(missing_ok=True)
        raise
    return target


def _open_directory(detected: DetectedLog, max_chunk_bytes: int, max_split_bytes: int) -> LogSource:
    path = detected.path
    losses: list[ReadLoss] = []
    metadata: BagMetadata | None = None
    if detected.metadata_file is not None:
        try:
            metadata = read_metadata(detected.metadata_file)
        except MetadataError as err:
            losses.append(
                ReadLoss(
                    LossKind.METADATA,
                    f"{err}; the storage files are read without it",
                    file=detected.metadata_file,
                )
            )
    files = detected.storage_files
    if metadata is not None:
        losses += compare_files(path, metadata, files)
    if not files:
        raise UnreadableLogError(path, "bag directory holds no .db3 or .mcap storage files")
    workdir: Path | None = None
    parts: list[StoragePart] = []
    message_compression = metadata is not None and metadata.compression_mode == "message"
    try:
        for file in files:
            storage = file
            try:
                if file.name.endswith(".zstd"):
                    workdir = workdir or Path(tempfile.mkdtemp(prefix="pickeval-bag-"))
                    storage = _decompress_file(file, workdir, max_split_bytes)
                parts.append(
                    _open_storage(
                        storage, message_compression=message_compression, max_chunk_bytes=max_chunk_bytes
                    )
                )
            except UnreadableLogError as err:
                losses.append(
                    ReadLoss(
                        LossKind.UNREADABLE_FILE,
                        err.reason,
                        messages_lost=_file_count(metadata, file),
                        file=file,
                    )
                )
    except OSError as err:
        raise UnreadableLogError(path, f"cannot read storage file: {err}") from err
    if not parts:
        reasons = "; ".join(f"{loss.file.name if loss.file else ''}: {loss.reason}" for loss in losses)
        raise UnreadableLogError(path, f"no storage file of the bag can be read ({reasons})")
    kinds = {"mcap" if ".mcap" in p.suffixes else "sqlite3" for p in files}
    fmt = (
        LogFormat.ROS2_MCAP
        if kinds == {"mcap"}
        else LogFormat.ROS2_SQLITE3
        if kinds == {"sqlite3"}
        else LogFormat.ROS2_MIXED
    )
    return LogSource(path, fmt, parts, storage_files=files, losses=losses, metadata=metadata, workdir=workdir)


def _file_count(metadata: BagMetadata | None, file: Path) -> int | None:
    return metadata.file_counts.get(file.name) if metadata else None


def open_log(
    path: Path,
    *,
    max_chunk_bytes: int = DEFAULT_MAX_CHUNK_BYTES,
    max_split_bytes: int = DEFAULT_MAX_SPLIT_BYTES,
) -> LogSource:
    """Open any supported log; raises :class:`LogReadError` (one line: path and reason) if unreadable.

    ``max_chunk_bytes``: the most bytes one chunk (or one compressed message) may inflate to; a chunk
    that declares or inflates to more is skipped and recorded as a loss (see :mod:`pickeval.logs.bounds`).
    ``max_split_bytes``: the most bytes a file-compressed split (``.mcap.zstd``, ``.db3.zstd``) may
    inflate to on disk; one that inflates to more, or into the last free space, is an unreadable file.
    """
    path = Path(path)
    try:
        detected = detect(path)
    except FormatError as err:
        raise UnreadableLogError(path, str(err)) from err
    if detected.container == "ros2-dir":
        return _open_directory(detected, max_chunk_bytes, max_split_bytes)
    try:
        part = _open_storage(path, max_chunk_bytes=max_chunk_bytes)
    except OSError as err:
        raise UnreadableLogError(path, f"cannot be read: {err.strerror or err}") from err
    if detected.container == "ros1":
        fmt = LogFormat.ROS1
    elif detected.container == "sqlite3":
        fmt = LogFormat.ROS2_SQLITE3
    else:
        fmt = LogFormat.ROS2_MCAP if mcap_profile(path) == "ros2" else LogFormat.MCAP
    if not part.channels and any(
        loss.kind in (LossKind.TRUNCATED, LossKind.UNREADABLE_FILE) for loss in part.losses
    ):
        reasons = "; ".join(loss.reason for loss in part.losses)
        raise UnreadableLogError(path, f"nothing could be recovered: {reasons}")
    return LogSource(path, fmt, [part], storage_files=[path], losses=[])
