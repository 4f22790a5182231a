"""The ``metadata.yaml`` of a rosbag2 directory, read leniently and checked against the storage files.

rosbags' directory reader trusts ``metadata.yaml``: a missing split, a file it does not list, or QoS
profiles that differ from the storage's make it fail or silently skip messages. Here the storage files
present are the truth; the metadata contributes expected counts and compression, and every
disagreement becomes a :class:`~pickeval.logs.raw.ReadLoss` of kind ``metadata``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import Any

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError

from pickeval.errors import LogReadError
from pickeval.logs.msgtypes import normalise_msgtype
from pickeval.logs.raw import ReadLoss


class MetadataError(LogReadError):
    """metadata.yaml cannot be used; the message says which key or why."""


@dataclass
class BagMetadata:
    storage: str | None
    files: list[str]
    topics: dict[str, tuple[str, int]]  # name -> (type, message count)
    compression_format: str | None = None
    compression_mode: str | None = None  # "file", "message" or None
    start_ns: int | None = None
    end_ns: int | None = None
    message_count: int | None = None
    file_counts: dict[str, int] = field(default_factory=dict)


def _get(mapping: Any, *keys: str) -> Any:
    value = mapping
    for key in keys:
        if not isinstance(value, dict) or key not in value:
            raise MetadataError(f"metadata.yaml has no {'.'.join(keys)}")
        value = value[key]
    return value


def read_metadata(path: Path) -> BagMetadata:
    """Parse ``path`` (a metadata.yaml); raises :class:`MetadataError` naming the missing field."""
    try:
        document = YAML(typ="safe").load(path.read_text())
    except (OSError, YAMLError, UnicodeDecodeError) as err:
        raise MetadataError(f"metadata.yaml cannot be parsed: {str(err).splitlines()[0]}") from err
    info = _get(document, "rosbag2_bagfile_information")
    topics: dict[str, tuple[str, int]] = {}
    for entry in _get(info, "topics_with_message_count") or []:
        name = _get(entry, "topic_metadata", "name")
        msgtype = normalise_msgtype(str(_get(entry, "topic_metadata", "type")))
        count = int(_get(entry, "message_count"))
        previous = topics.get(name, (msgtype, 0))
        topics[name] = (previous[0], previous[1] + count)
    mode = str(info.get("compression_mode") or "").lower() or None
    message_count = info.get("message_count")
    start = info.get("starting_time", {}).get("nanoseconds_since_epoch")
    duration = info.get("duration", {}).get("nanoseconds")
    has_messages = bool(message_count)
    file_counts = {
        PurePath(str(f.get("path", ""))).name: int(f["message_count"])
        for f in info.get("files") or []
        if isinstance(f, dict) and "message_count" in f
    }
    return BagMetadata(
        storage=info.get("storage_identifier"),
        files=[PurePath(str(p)).name for p in info.get("relative_file_paths") or []],
        topics=topics,
        compression_format=info.get("compression_format") or None,
        compression_mode=None if mode == "none" else mode,
        start_ns=int(start) if has_messages and start is not None else None,
        end_ns=int(start) + int(duration)
        if has_messages and start is not None and duration is not None
        else None,
        message_count=int(message_count) if message_count is not None else None,
        file_counts=file_counts,
    )


def compare_files(directory: Path, metadata: BagMetadata, present: list[Path]) -> list[ReadLoss]:
    """Disagreements between the files metadata.yaml lists and those in ``directory``."""
    losses = []
    names = {p.name for p in present}
    for name in metadata.files:
        if name not in names:
            lost = metadata.file_counts.get(name)
            losses.append(
                ReadLoss(
                    "metadata",
                    f"metadata.yaml lists {name}, which is missing from the bag directory"
                    + (f" ({lost} messages)" if lost is not None else ""),
                    messages_lost=lost,
                    file=directory / name,
                )
            )
    for path in present:
        if path.name not in metadata.files:
            losses.append(
                ReadLoss(
                    "metadata",
                    f"{path.name} is not listed in metadata.yaml; it is read as part of the bag",
                    messages_lost=0,
                    file=path,
                )
            )
    return losses
