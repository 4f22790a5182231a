"""A snapshot of the lake: one version of the manifest and every table at the version it recorded.

Delta commits one table at a time; the manifest (itself a Delta table, ``<lake>/manifest/``) is
committed last and records the version of every table its commit made. Reading the manifest at a
version, then each table at its recorded version, gives one consistent lake across tables: a table
committed after the manifest's last commit (a run killed before its manifest commit) is not seen.
The lake's version is the manifest's; `read_snapshot` with ``version`` reads an old one (time travel,
until ``pickeval lake vacuum`` removes its files).

The manifest table holds one file: the sources (`pickeval.lake.manifest`), with the table versions
and the lake format in its Parquet metadata.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pickeval.errors import ConfigError, LakeError
from pickeval.lake import delta, layout, storage
from pickeval.lake.manifest import Manifest
from pickeval.lake.parquet import open_file
from pickeval.schemas.version import LAKE_FORMAT_KEY, check_lake_format

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

    from deltalake import DeltaTable

__all__ = [
    "MANIFEST_TABLE",
    "TABLE_VERSIONS_KEY",
    "NoSuchSnapshotError",
    "Snapshot",
    "manifest_file",
    "manifest_log_stamp",
    "read_snapshot",
]

MANIFEST_TABLE = "manifest"
"""The manifest's Delta table folder in the lake."""
TABLE_VERSIONS_KEY = b"pickeval.table_versions"


class NoSuchSnapshotError(LakeError, ConfigError):
    """A version asked for (``--as-of``) that the lake does not have (any more): bad usage (exit 2),
    since the fix is another version (`pickeval lake history` lists them)."""


@dataclass(frozen=True)
class Snapshot:
    """The lake at one manifest version; ``version`` None for a lake with no commit yet."""

    lake: Path
    version: int | None
    table_versions: Mapping[str, int]
    manifest: Manifest
    manifest_path: Path | None = None  # the manifest's one file at this version
    _files: dict[str, list[Path]] = field(default_factory=dict, compare=False, repr=False)

    def has_table(self, table: str) -> bool:
        """Whether a commit of this snapshot wrote ``table``."""
        return table in self.table_versions

    def files(self, table: str) -> list[Path]:
        """The data files of ``table`` in this snapshot, sorted; none for a table that no commit
        recorded (its files, if any, are not committed)."""
        if table not in self._files:
            self._files[table] = self._read_files(table)
        return self._files[table]

    def _read_files(self, table: str) -> list[Path]:
        root = self.lake / table
        version = self.table_versions.get(table)
        if version is None:
            return []
        if not delta.has_log(root):
            return []  # a copy of the lake without this table (e.g. without scene images)
        return sorted(root / rel for rel in delta.relative_files(delta.table_at(root, version)))


def manifest_log_stamp(lake: Path) -> int:
    """A number that grows with every commit of the lake (the manifest log's entries), cheap to read:
    a long-lived reader re-reads its snapshot only when it changed."""
    if storage.is_remote(lake):
        return sum(1 for _ in storage.list_files(lake / MANIFEST_TABLE / delta.LOG_FOLDER)) or -1
    try:
        with os.scandir(lake / MANIFEST_TABLE / delta.LOG_FOLDER) as entries:
            return sum(1 for _ in entries)
    except FileNotFoundError:
        return -1


def _manifest_file(root: Path, table: DeltaTable) -> Path:
    files = delta.relative_files(table)
    if len(files) != 1:
        msg = (
            f"{root}: the manifest at version {table.version()} lists {len(files)} files, one expected; "
            "run `pickeval lake check --lake LAKE`"
        )
        raise delta.DamagedLogError(msg)
    return root / files[0]


def manifest_file(lake: Path, version: int | None = None) -> Path:
    """The manifest's file at ``version`` (default: the latest)."""
    root = lake / MANIFEST_TABLE
    return _manifest_file(root, delta.open_table(root, version))


def read_snapshot(lake: Path, version: int | None = None, *, migrating: bool = False) -> Snapshot:
    """The snapshot of ``lake`` at manifest ``version`` (default: the latest).

    A format-4 lake (``manifest.parquet``, no manifest table) is refused with the migration command,
    unless ``migrating`` (the migration's own transaction, which starts from no snapshot).
    """
    root = lake / MANIFEST_TABLE
    if not delta.has_log(root):
        if storage.exists(lake / layout.MANIFEST_FILE) and not migrating:
            check_lake_format(None, where=str(lake))
        if version is not None:
            msg = f"{lake}: no snapshot {version}: the lake has no commit yet"
            raise NoSuchSnapshotError(msg)
        return Snapshot(lake, None, {}, Manifest())
    if version is not None and version < 0:
        msg = f"{lake}: no snapshot {version}; lake versions start at 0 (`pickeval lake history`)"
        raise NoSuchSnapshotError(msg)
    try:
        table = delta.latest_table(root) if version is None else delta.open_table(root, version)
    except delta.DamagedLogError:
        if version is None:
            raise
        latest = delta.open_table(root).version()
        if version <= latest:
            raise
        msg = f"{lake}: no snapshot {version}; the lake's latest is {latest}"
        raise NoSuchSnapshotError(msg) from None
    path = _manifest_file(root, table)
    pf = open_file(path)
    metadata = pf.schema_arrow.metadata or {}
    check_lake_format(metadata.get(LAKE_FORMAT_KEY), where=str(lake))
    versions = json.loads(metadata.get(TABLE_VERSIONS_KEY, b"{}"))
    manifest = Manifest.from_table(pf.read())
    versions = {str(k): int(v) for k, v in versions.items()}
    return Snapshot(lake, table.version(), versions, manifest, manifest_path=path)
