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

from ruamel.yaml.error import YAMLError

from pickeval.config.yaml_text import load_yaml
from pickeval.errors import LogReadError
from pickeval.logs.msgtypes import normalise_msgtype
from pickeval.logs.raw import LossKind, ReadLoss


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


def _wrong(key: str, value: Any, expected: str) -> MetadataError:
    shown = repr(value)
    shown = shown if len(shown) <= 40 else shown[:37] + "..."
    return MetadataError(f"metadata.yaml: {key} is {shown}, not {expected}")


def _int(value: Any, key: str) -> int:
    # YAML gives ints; a bool is an int to Python but not a count.
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    raise _wrong(key, value, "an integer")


def _text(value: Any, key: str) -> str:
    if isinstance(value, str):
        return value
    raise _wrong(key, value, "a string")


def _optional_text(mapping: dict[str, Any], key: str) -> str | None:
    value = mapping.get(key)
    return None if value is None else _text(value, key)


def _mapping(value: Any, key: str) -> dict[str, Any]:
    if isinstance(value, dict):
        return value
    raise _wrong(key, value, "a mapping")


def _list(value: Any, key: str) -> list[Any]:
    if value is None:
        return []
    if isinstance(value, list):
        return value
    raise _wrong(key, value, "a list")


def _nanoseconds(info: dict[str, Any], key: str, field_name: str) -> int | None:
    if info.get(key) is None:
        return None
    value = _mapping(info[key], key).get(field_name)
    return None if value is None else _int(value, f"{key}.{field_name}")


def read_metadata(path: Path) -> BagMetadata:
    """Parse ``path`` (a metadata.yaml); raises :class:`MetadataError` naming the missing field, or the
    key whose value has the wrong type."""
    try:
        document = load_yaml(path.read_text(encoding="utf-8"))  # no aliases: no billion laughs
    except (OSError, YAMLError, UnicodeDecodeError) as err:
        raise MetadataError(f"metadata.yaml cannot be parsed: {str(err).splitlines()[0]}") from err
    info = _mapping(_get(document, "rosbag2_bagfile_information"), "rosbag2_bagfile_information")
    topics: dict[str, tuple[str, int]] = {}
    for i, entry in enumerate(_list(info.get("topics_with_message_count"), "topics_with_message_count")):
        key = f"topics_with_message_count[{i}]"
        topic = _mapping(_get(_mapping(entry, key), "topic_metadata"), f"{key}.topic_metadata")
        name = _text(_get(topic, "name"), f"{key}.topic_metadata.name")
        msgtype = normalise_msgtype(_text(_get(topic, "type"), f"{key}.topic_metadata.type"))
        count = _int(_get(entry, "message_count"), f"{key}.message_count")
        previous = topics.get(name, (msgtype, 0))
        topics[name] = (previous[0], previous[1] + count)
    mode = (_optional_text(info, "compression_mode") or "").lower() or None
    message_count = (
        None if info.get("message_count") is None else _int(info["message_count"], "message_count")
    )
    start = _nanoseconds(info, "starting_time", "nanoseconds_since_epoch")
    duration = _nanoseconds(info, "duration", "nanoseconds")
    has_messages = bool(message_count)
    file_counts: dict[str, int] = {}
    for i, entry in enumerate(_list(info.get("files"), "files")):
        if isinstance(entry, dict) and "message_count" in entry:
            file_path = _text(entry.get("path", ""), f"files[{i}].path")
            file_counts[PurePath(file_path).name] = _int(entry["message_count"], f"files[{i}].message_count")
    relative = _list(info.get("relative_file_paths"), "relative_file_paths")
    return BagMetadata(
        storage=_optional_text(info, "storage_identifier"),
        files=[PurePath(_text(p, f"relative_file_paths[{i}]")).name for i, p in enumerate(relative)],
        topics=topics,
        compression_format=_optional_text(info, "compression_format") or None,
        compression_mode=None if mode == "none" else mode,
        start_ns=start if has_messages else None,
        end_ns=start + duration if has_messages and start is not None and duration is not None else None,
        message_count=message_count,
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
                    LossKind.METADATA,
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
                    LossKind.METADATA,
                    f"{path.name} is not listed in metadata.yaml; it is read as part of the bag",
                    messages_lost=0,
                    file=path,
                )
            )
    return losses
