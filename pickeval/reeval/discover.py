"""Finding checkpoints in a folder tree and naming each by the content of its files.

A checkpoint is a folder holding ``pickeval-model.json`` (shallow, deep, any kind). Its registry id
is a sha256 over the relative path and sha256 of every file in it, so a checkpoint moved elsewhere
keeps its id and one whose weights changed gets a new one, even where the metadata file cannot be
read (a damaged checkpoint is still recorded, once). A symbolic link to a checkpoint folder is one
more path of it (found, and listed with the folder it points to as one checkpoint).

Some checkpoint folders hold no model to score: the pretraining stage of the deep model
(``<out>.pretrain`` of `train deep`, the ``pretrain-*`` folders of an ablation) is an encoder without a
classifier head. They are found, named by their path and skipped with the reason, never hashed,
recorded or failed.

Hashing is what a pass costs: a `DigestCache` lets a pass hash only the files whose size, mtime or
inode changed. A folder still being copied is not judged: `unsettled` tells the folders whose files
changed across a short wait, and a pass looks at them again next time.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

from pickeval.models.checkpoint import MAX_METADATA_BYTES, METADATA_FILE, file_sha256

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

    from pickeval.reeval.digests import DigestCache

__all__ = ["NOT_SCORABLE", "FoundCheckpoint", "describe", "find_checkpoints", "folder_digest", "unsettled"]

# Kinds of checkpoint that are not models of pick success, and why (the kind strings as their writers
# stamp them: `pickeval.models.deep.finetune.PRETRAIN_KIND`, read here without importing torch).
NOT_SCORABLE = {
    "deep-pretrain": (
        "a pretraining checkpoint (the encoder `train deep` finetunes from), not a model of pick "
        "success; not scored"
    ),
}


@dataclass(frozen=True)
class FoundCheckpoint:
    path: Path
    checkpoint_id: str
    created: datetime  # when pickeval-model.json was written (its modification time)
    error: str = ""  # why the folder could not be read ('' when it could)
    skipped: str = ""  # why the folder is not scored ('' when it is): see NOT_SCORABLE


def _files(folder: Path) -> Iterator[tuple[str, Path]]:
    """(relative name, path) of every file under ``folder``, hidden ones aside (a writer's temporary
    files), in name order."""
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if any(part.startswith(".") for part in relative.parts) or not path.is_file():
            continue
        yield relative.as_posix(), path


def folder_digest(folder: Path, *, cache: DigestCache | None = None) -> str:
    """sha256 over (relative path, sha256) of every file under ``folder``, hidden files aside;
    ``cache`` hashes only the files it does not know unchanged. `OSError` when a file cannot be read."""
    entries = [[name, cache.sha256(path) if cache else file_sha256(path)] for name, path in _files(folder)]
    return hashlib.sha256(json.dumps(entries, separators=(",", ":")).encode()).hexdigest()


def _state(folder: Path) -> tuple[tuple[str, int, int], ...] | None:
    """Name, size and mtime of every file of ``folder`` (None when it cannot be listed)."""
    try:
        return tuple((name, (st := path.stat()).st_size, st.st_mtime_ns) for name, path in _files(folder))
    except OSError:
        return None


def unsettled(folders: Sequence[Path], *, wait_s: float) -> set[Path]:
    """The folders whose files (names, sizes, mtimes) change across ``wait_s`` seconds: still being
    written or copied, so not judged yet. One wait for all of them; none when ``wait_s`` is 0."""
    if wait_s <= 0 or not folders:
        return set()
    before = {folder: _state(folder) for folder in folders}
    time.sleep(wait_s)
    return {folder for folder in folders if _state(folder) != before[folder]}


def _metadata_files(root: Path) -> list[Path]:
    """Every ``pickeval-model.json`` under ``root``, hidden folders aside, through symbolic links to
    folders too (a ``current -> v3`` link is a second path of ``v3``); a link back to a folder above
    it is not followed, so a cycle ends."""
    files = []
    for top, folders, names in os.walk(root, followlinks=True):
        here = Path(top)
        inside = here.resolve()
        folders[:] = sorted(
            name
            for name in folders
            if not name.startswith(".")
            and not ((here / name).is_symlink() and inside.is_relative_to((here / name).resolve()))
        )
        if METADATA_FILE in names:
            files.append(here / METADATA_FILE)
    return sorted(files)


def find_checkpoints(root: Path, *, cache: DigestCache | None = None) -> list[FoundCheckpoint]:
    """Every checkpoint folder under ``root`` (``root`` itself included), in path order; ``cache``
    spares hashing the files known unchanged."""
    found = []
    for meta in _metadata_files(root):
        folder = meta.parent
        created = datetime.fromtimestamp(meta.stat().st_mtime, UTC).replace(microsecond=0)
        kind = describe(folder)[0]
        if kind in NOT_SCORABLE:
            digest = hashlib.sha256(f"not scorable:{folder.resolve()}".encode()).hexdigest()
            found.append(FoundCheckpoint(folder, digest, created, skipped=NOT_SCORABLE[kind]))
            continue
        try:
            found.append(FoundCheckpoint(folder, folder_digest(folder, cache=cache), created))
        except OSError as err:
            # Unreadable: named by its path, so the same broken folder is recorded once.
            digest = hashlib.sha256(f"unreadable:{folder.resolve()}".encode()).hexdigest()
            reason = f"{folder}: cannot be read ({err.strerror or err}); fix its permissions or remove it"
            found.append(FoundCheckpoint(folder, digest, created, reason))
    return found


def describe(folder: Path) -> tuple[str, str]:
    """(kind, name) as the metadata file states them, unchecked: for naming a checkpoint that failed
    its checks ('' where the file cannot be read)."""
    path = folder / METADATA_FILE
    try:
        # A regular file of bounded size only: a link to /dev/zero or a FIFO never ends, a huge file
        # would be read whole (the checks of `read_checkpoint` refuse both, later, in a child process).
        if not path.is_file() or path.stat().st_size > MAX_METADATA_BYTES:
            return "", ""
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError):
        return "", ""
    if not isinstance(data, dict):
        return "", ""
    kind, name = data.get("kind"), data.get("name")
    return (kind if isinstance(kind, str) else ""), (name if isinstance(name, str) else "")
