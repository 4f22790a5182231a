"""The content digests of checkpoint files, hashed once: a cache beside the registry (a hidden file in
the lake folder) keeps each file's sha256 with a cheap fingerprint of it (size, mtime in nanoseconds,
inode), and a pass hashes only the files whose fingerprint changed. Without it every pass read every
byte of every checkpoint (a 20 GB weight file made a "nothing new" pass take 50 s).

A file written within the last few seconds is hashed but not cached: a second write within the same
mtime tick would keep its size and mtime, so its fingerprint is trusted only once it is older than that.
The cache is only a cache: a missing, damaged or other-version file is rebuilt, never an error.
"""

from __future__ import annotations

import json
import os
import time
from typing import TYPE_CHECKING

from pickeval.models.checkpoint import file_sha256

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["DIGEST_CACHE", "DigestCache"]

DIGEST_CACHE = ".pickeval-reeval-digests.json"
_FORMAT_VERSION = 1
_RACY_NS = 3_000_000_000  # younger files are hashed every pass (see the module's note)

Fingerprint = tuple[int, int, int]


def _fingerprint(stat: os.stat_result) -> Fingerprint:
    return stat.st_size, stat.st_mtime_ns, stat.st_ino


class DigestCache:
    """sha256 of files by real path, trusted while their fingerprint is unchanged. `sha256` of a file
    reads the cache or hashes it; `save` keeps what this pass used (files gone from the tree drop out)."""

    def __init__(self, path: Path | None, entries: dict[str, tuple[Fingerprint, str]] | None = None) -> None:
        self.path = path
        self._known = dict(entries or {})
        self._used: dict[str, tuple[Fingerprint, str]] = {}
        self.hashed = 0  # files hashed by this cache (the others were known)

    @classmethod
    def load(cls, path: Path) -> DigestCache:
        try:
            data = json.loads(path.read_text())
            if data["format_version"] != _FORMAT_VERSION:
                return cls(path)  # another pickeval's cache: rebuilt
            entries = {
                str(name): ((int(size), int(mtime), int(inode)), str(sha))
                for name, (size, mtime, inode, sha) in data["files"].items()
            }
        except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError):
            return cls(path)
        return cls(path, entries)

    def sha256(self, file: Path) -> str:
        """The sha256 of ``file`` (`OSError` when it cannot be read)."""
        real = file.resolve()
        name = str(real)
        before = _fingerprint(real.stat())
        known = self._known.get(name)
        if known is not None and known[0] == before:
            self._used[name] = known
            return known[1]
        sha = file_sha256(file)
        self.hashed += 1
        after = _fingerprint(real.stat())
        if after == before and time.time_ns() - after[1] > _RACY_NS:
            self._used[name] = (after, sha)
        return sha

    def save(self) -> None:
        """Write what this pass used, atomically; a cache that cannot be written is left as it was (the
        next pass hashes again)."""
        if self.path is None or self._used == self._known:
            return
        payload = {
            "format_version": _FORMAT_VERSION,
            "files": {name: [*fp, sha] for name, (fp, sha) in sorted(self._used.items())},
        }
        tmp = self.path.with_name(f"{self.path.name}.{os.getpid()}.tmp")
        try:
            tmp.write_text(json.dumps(payload, separators=(",", ":")))
            tmp.replace(self.path)
        except OSError:
            tmp.unlink(missing_ok=True)
