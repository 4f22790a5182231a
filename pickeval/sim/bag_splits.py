"""Split recordings in rosbag2's own layout: one bag directory, several storage files, one metadata.yaml.

rosbags' writer writes one storage file per bag. A split recording (``ros2 bag record --max-bag-size``)
is one directory holding ``<name>_0.mcap``, ``<name>_1.mcap``, ... and a ``metadata.yaml`` that lists
every file with its own start, duration and count. Each split is written as a bag of its own in a
hidden folder, its storage file moved into the bag directory, and the metadata merged at the end.
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING, Any

from ruamel.yaml import YAML

from pickeval.config.yaml_text import load_yaml

if TYPE_CHECKING:
    from pathlib import Path

_KEY = "rosbag2_bagfile_information"


def _yaml() -> YAML:
    yaml = YAML(typ="safe", pure=True)
    yaml.default_flow_style = False
    yaml.representer.ignore_aliases = lambda _data: True  # pickeval's reader refuses aliases
    return yaml


def adopt_split(split_dir: Path, bag_dir: Path, *, name: str) -> dict[str, Any]:
    """Move the storage file of the finished bag ``split_dir`` into ``bag_dir`` as ``name``; its metadata."""
    (storage,) = (p for p in split_dir.iterdir() if p.name != "metadata.yaml")
    info = load_yaml((split_dir / "metadata.yaml").read_text())[_KEY]
    target = bag_dir / (name + storage.suffix)
    storage.rename(target)
    shutil.rmtree(split_dir)
    for entry in info["files"]:
        entry["path"] = target.name
    info["relative_file_paths"] = [target.name]
    return dict(info)


def merged_metadata(parts: list[dict[str, Any]]) -> dict[str, Any]:
    """One bag's metadata from the metadata of its splits, in order."""
    if not parts:
        msg = "a bag needs at least one split"
        raise ValueError(msg)
    merged = dict(parts[0])
    starts = [p["starting_time"]["nanoseconds_since_epoch"] for p in parts]
    ends = [s + p["duration"]["nanoseconds"] for s, p in zip(starts, parts, strict=True)]
    merged["starting_time"] = {"nanoseconds_since_epoch": min(starts)}
    merged["duration"] = {"nanoseconds": max(ends) - min(starts)}
    merged["message_count"] = sum(p["message_count"] for p in parts)
    merged["files"] = [entry for p in parts for entry in p["files"]]
    merged["relative_file_paths"] = [path for p in parts for path in p["relative_file_paths"]]
    topics: dict[str, dict[str, Any]] = {}
    for part in parts:
        for entry in part["topics_with_message_count"]:
            name = entry["topic_metadata"]["name"]
            if name in topics:
                topics[name]["message_count"] += entry["message_count"]
            else:
                topics[name] = {
                    "message_count": entry["message_count"],
                    "topic_metadata": entry["topic_metadata"],
                }
    merged["topics_with_message_count"] = list(topics.values())
    return merged


def write_metadata(bag_dir: Path, info: dict[str, Any]) -> None:
    with (bag_dir / "metadata.yaml").open("w") as f:
        _yaml().dump({_KEY: info}, f)
