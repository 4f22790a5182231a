"""Recognise log files by their content, and find the logs under a set of paths.

A *log* is one of: a ROS 1 ``.bag`` file, a ROS 2 bag directory (``metadata.yaml`` and/or split storage
files ``<name>_<N>.db3|.mcap``), a lone ``.db3`` file, or a lone ``.mcap`` file (any profile).
Suffixes only say where to look; the first bytes decide what a file is, so a renamed or foreign file
gives one clear reason instead of a parser's traceback.
"""

from __future__ import annotations

import errno
import re
import stat
import struct
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pickeval.errors import LogReadError

if TYPE_CHECKING:
    import os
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


def _file_kind(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISDIR(mode):
        return "a directory"
    return "not a regular file"


def not_regular_reason(path: Path) -> str | None:
    """Why ``path`` cannot be read as a log file without opening it, or None for a regular file.

    Opening a FIFO blocks until a writer comes, and a device such as /dev/zero never ends: both are
    refused from their ``stat`` alone, before any ``open``.
    """
    try:
        mode = path.stat().st_mode
    except OSError as err:
        if err.errno == errno.ELOOP:
            return "symlink loop"
        if path.is_symlink():
            return "broken symlink"
        return f"cannot be read: {err.strerror or err}"
    if stat.S_ISREG(mode):
        return None
    return f"not a regular file ({_file_kind(mode)})"


def sniff_file(path: Path) -> str:
    """``ros1``, ``mcap``, ``sqlite3`` or ``zstd`` from the first bytes of ``path``."""
    if (reason := not_regular_reason(path)) is not None:
        raise FormatError(reason)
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
    """The regular storage files of a bag directory (a FIFO or device named like one is left out)."""
    files = [
        p for p in directory.iterdir() if p.name.endswith(STORAGE_SUFFIXES) and not_regular_reason(p) is None
    ]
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
        if path.is_symlink():
            raise FormatError(not_regular_reason(path) or "broken symlink")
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


@dataclass
class LogSearch:
    """What :func:`search_logs` found: the logs, and the paths it passed over with one line of reason
    each (a FIFO or device named like a log, a symlink loop, an unreadable folder)."""

    logs: list[Path] = field(default_factory=list)
    skipped: list[tuple[Path, str]] = field(default_factory=list)

    def skipped_lines(self) -> list[str]:
        """``"<path>: skipped: <reason>"`` for each path passed over, for a person to read."""
        return [f"{path}: skipped: {reason}" for path, reason in self.skipped]


def search_logs(paths: Iterable[Path]) -> LogSearch:
    """Logs named by or found under ``paths``: files as given, bag directories once, folders searched.

    A bag directory is not searched further (its split files belong to it). Order is stable: the
    order of ``paths``, then sorted names within each folder; duplicates are dropped. Only regular
    files are logs: a FIFO, a device or a symlink loop is passed over with its reason (never opened,
    so never waited on), and a folder reached twice through symlinks is searched once.
    """
    search = LogSearch()
    seen: set[Path] = set()
    searched: set[tuple[int, int]] = set()  # (device, inode) of the folders searched

    def add(p: Path) -> None:
        try:
            key = p.resolve()
        except (OSError, RuntimeError):  # RuntimeError: a symlink loop, on Python 3.11
            key = p.absolute()
        if key not in seen:
            seen.add(key)
            search.logs.append(p)

    def walk(directory: Path, info: os.stat_result) -> None:
        if (info.st_dev, info.st_ino) in searched:
            search.skipped.append((directory, "folder already searched (a symlink leads back to it)"))
            return
        searched.add((info.st_dev, info.st_ino))
        try:
            if is_bag_directory(directory):
                add(directory)
                return
            children = sorted(directory.iterdir(), key=lambda p: split_sort_key(p))
        except OSError as err:
            search.skipped.append((directory, f"folder cannot be read: {err.strerror or err}"))
            return
        for child in children:
            try:
                child_info = child.stat()
            except OSError:
                if child.suffix in LOG_SUFFIXES or child.is_symlink():
                    search.skipped.append((child, not_regular_reason(child) or "cannot be read"))
                continue
            if stat.S_ISDIR(child_info.st_mode):
                walk(child, child_info)
            elif child.suffix in LOG_SUFFIXES:
                if (reason := not_regular_reason(child)) is None:
                    add(child)
                else:
                    search.skipped.append((child, reason))

    for path in paths:
        try:
            info = path.stat()
        except OSError:
            if path.is_symlink():
                search.skipped.append((path, not_regular_reason(path) or "cannot be read"))
            else:
                add(path)  # named explicitly: reading it reports why it cannot be read
            continue
        if stat.S_ISDIR(info.st_mode):
            walk(path, info)
        elif stat.S_ISREG(info.st_mode):
            add(path)  # named explicitly: reading it reports what it is (or why it cannot be read)
        else:
            search.skipped.append((path, f"not a regular file ({_file_kind(info.st_mode)})"))
    return search


def find_logs(paths: Iterable[Path]) -> list[Path]:
    """The logs of :func:`search_logs`; the paths it passed over are left out."""
    return search_logs(paths).logs
