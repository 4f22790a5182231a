"""Recognise log files by their content, and find the logs under a set of paths.

A *log* is one of: a ROS 1 ``.bag`` file, a ROS 2 bag directory (``metadata.yaml`` and/or split storage
files ``<name>_<N>.db3|.mcap``), a lone ``.db3`` file, or a lone ``.mcap`` file (any profile).
Suffixes only say where to look; the first bytes decide what a file is, so a renamed or foreign file
gives one clear reason instead of a parser's traceback.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from typing import TYPE_CHECKING

from pickeval.errors import LogReadError

if TYPE_CHECKING:
    from collections.abc import Iterable
    from pathlib import Path

MAGIC_ROS1 = b"#ROSBAG V2.0\n"
MAGIC_MCAP = b"\x89MCAP0\r\n"
MAGIC_SQLITE = b"SQLite format 3\x00"
MAGIC_ZSTD = b"\x28\xb5\x2f\xfd"
_MCAP_HEADER_OPCODE = 0x01

LOG_SUFFIXES = (".bag", ".db3", ".mcap")
STORAGE_SUFFIXES = (".db3", ".mcap", ".db3.zstd", ".mcap.zstd")
METADATA_FILE = "metadata.yaml"
_SPLIT_NAME = re.compile(r"^(?P<prefix>.+)_(?P<index>\d+)\.(?P<ext>db3|mcap)(?:\.zstd)?$")


class FormatError(LogReadError):
    """A path is not a log pickeval can read; the message is the reason, without the path."""


@dataclass(frozen=True)
class DetectedLog:
    """What a path holds. ``container``: ``ros1``, ``ros2-dir``, ``mcap`` or ``sqlite3``."""

    path: Path
    container: str
    storage_files: list[Path]
    metadata_file: Path | None


def sniff_file(path: Path) -> str:
    """``ros1``, ``mcap``, ``sqlite3`` or ``zstd`` from the first bytes of ``path``."""
    try:
        with path.open("rb") as f:
            head = f.read(16)
    except OSError as err:
        raise FormatError(f"cannot be opened: {err.strerror or err}") from err
    if not head:
        raise FormatError("empty file (0 bytes); it holds no log")
    if head.startswith(MAGIC_ROS1):
        return "ros1"
    if head.startswith(MAGIC_MCAP):
        return "mcap"
    if head.startswith(MAGIC_SQLITE):
        return "sqlite3"
    if head.startswith(MAGIC_ZSTD):
        return "zstd"
    if head.startswith(b"#ROSBAG V"):
        version = head.split(b"\n", 1)[0].decode(errors="replace")
        raise FormatError(f"ROS 1 bag of unsupported version {version!r}; only V2.0 bags can be read")
    if len(head) < len(MAGIC_MCAP) and (MAGIC_MCAP.startswith(head) or MAGIC_ROS1.startswith(head)):
        raise FormatError(f"only {len(head)} bytes: truncated before the end of the file magic")
    raise FormatError(
        f"not a ROS bag, MCAP or sqlite3 file (starts with {head[:8]!r}); "
        "expected a .bag, .db3 or .mcap log or a rosbag2 directory"
    )


def mcap_profile(path: Path) -> str:
    """The profile of an MCAP file's header record (``ros2``, ``ros1``, ``""``...)."""
    with path.open("rb") as f:
        head = f.read(len(MAGIC_MCAP) + 1 + 8 + 4)
        if len(head) < len(MAGIC_MCAP) + 13 or head[len(MAGIC_MCAP)] != _MCAP_HEADER_OPCODE:
            return ""
        (length,) = struct.unpack_from("<I", head, len(MAGIC_MCAP) + 9)
        return f.read(min(length, 256)).decode(errors="replace")


def split_sort_key(path: Path) -> tuple[str, int, str]:
    """Orders ``bag_2.mcap`` before ``bag_10.mcap`` (numeric split index, not text order)."""
    if match := _SPLIT_NAME.match(path.name):
        return (match["prefix"], int(match["index"]), path.name)
    return (path.name, -1, path.name)


def storage_files_in(directory: Path) -> list[Path]:
    files = [p for p in directory.iterdir() if p.is_file() and p.name.endswith(STORAGE_SUFFIXES)]
    return sorted(files, key=split_sort_key)


def is_bag_directory(directory: Path) -> bool:
    """A rosbag2 directory: it has ``metadata.yaml``, or its storage files are splits of one bag."""
    if (directory / METADATA_FILE).is_file():
        return True
    files = storage_files_in(directory)
    if not files:
        return False
    matches = [_SPLIT_NAME.match(p.name) for p in files]
    return all(matches) and len({(m["prefix"], m["ext"]) for m in matches if m}) == 1


def detect(path: Path) -> DetectedLog:
    """Classify ``path``; raises :class:`FormatError` with the reason when it is not a readable log."""
    if not path.exists():
        raise FormatError("no such file or directory")
    if path.is_dir():
        metadata = path / METADATA_FILE
        files = storage_files_in(path)
        if not files and not metadata.is_file():
            raise FormatError(
                "directory holds no metadata.yaml and no .db3/.mcap files; it is not a rosbag2 bag "
                "(use `find_logs` to search folders)"
            )
        return DetectedLog(path, "ros2-dir", files, metadata if metadata.is_file() else None)
    kind = sniff_file(path)
    if kind == "zstd":
        raise FormatError(
            "zstd-compressed file: a file-compressed rosbag2 split; open its bag directory instead"
        )
    container = {"ros1": "ros1", "mcap": "mcap", "sqlite3": "sqlite3"}[kind]
    return DetectedLog(path, container, [path], None)


def find_logs(paths: Iterable[Path]) -> list[Path]:
    """Logs named by or found under ``paths``: files as given, bag directories once, folders searched.

    A bag directory is not searched further (its split files belong to it). Order is stable: the
    order of ``paths``, then sorted names within each folder; duplicates are dropped.
    """
    found: list[Path] = []
    seen: set[Path] = set()

    def add(p: Path) -> None:
        key = p.resolve()
        if key not in seen:
            seen.add(key)
            found.append(p)

    def walk(directory: Path) -> None:
        if is_bag_directory(directory):
            add(directory)
            return
        for child in sorted(directory.iterdir(), key=lambda p: split_sort_key(p)):
            if child.is_dir():
                walk(child)
            elif child.suffix in LOG_SUFFIXES:
                add(child)

    for path in paths:
        if path.is_dir():
            walk(path)
        else:
            add(path)  # named explicitly: reading it reports what it is (or why it cannot be read)
    return found
