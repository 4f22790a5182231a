"""Commits that survive a power cut: the one way the lake and ingest move a finished file into place.

A rename is atomic, but on its own it is not durable: after a power cut the kernel may have written
the new directory entry before the file's data (a whole-looking file of zeros), or neither. So every
commit here goes

1. the file's bytes are written under a temporary name (by the caller) and flushed;
2. ``fsync`` of the temporary file: its data and size are on disk before any name points at them;
3. ``os.replace`` onto the final name: readers see the old file or the new one, never a mix;
4. ``fsync`` of the folder holding the final name: the rename itself is on disk.

Folders created for a commit are made durable too (`make_folder` fsyncs the parent of each new folder),
so a new partition folder cannot vanish while the manifest that lists its files survives. Deleting
files is never fsynced: a deletion lost in a power cut leaves a leftover that the next run removes.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["commit_rename", "fsync_file", "fsync_folder", "make_folder"]


def fsync_file(path: Path) -> None:
    """Flush ``path``'s data and metadata to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def fsync_folder(folder: Path) -> None:
    """Flush ``folder``'s entries (names created, renamed into or out of it) to the disk."""
    fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def make_folder(folder: Path) -> None:
    """Create ``folder`` and its missing parents, each new entry on disk before this returns."""
    missing = []
    probe = folder
    while not probe.is_dir():
        missing.append(probe)
        probe = probe.parent
    for new in reversed(missing):
        try:
            new.mkdir()
        except FileExistsError:
            if not new.is_dir():
                raise
        fsync_folder(new.parent)


def commit_rename(tmp: Path, target: Path) -> None:
    """Move the finished file ``tmp`` onto ``target`` durably: fsync ``tmp``, rename, fsync the folder.

    ``target``'s folder must exist (`make_folder`); ``tmp`` should be on the same file system (a
    hidden name beside ``target``, or the lake's staging folder) so that the rename is atomic.
    """
    fsync_file(tmp)
    tmp.replace(target)
    fsync_folder(target.parent)
