"""``pickeval lake vacuum`` and ``history``: the files no snapshot needs any more, and the versions.

A removed file (a replaced source's, a pruned feature file's) stays on disk so that older snapshots
read it; a killed run's files were never committed. Vacuum deletes both once they are older than the
retention (``retain_hours``, default a week as in Delta), table by table with delta-rs's full vacuum,
after rolling back a cut transaction (so that no file the latest snapshot lists is taken). Snapshots
older than the retention may then miss files: time travel reaches back ``retain_hours``. A dry run
(the default, as in delta-rs) lists the files and deletes nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from pickeval.errors import ConfigError
from pickeval.lake import delta, storage
from pickeval.lake.snapshot import MANIFEST_TABLE, read_snapshot
from pickeval.lake.transaction import recover, transaction

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["DEFAULT_RETAIN_HOURS", "LakeVersion", "VacuumReport", "history", "vacuum_lake"]

DEFAULT_RETAIN_HOURS = 168


@dataclass
class VacuumReport:
    dry_run: bool
    files: dict[str, list[str]] = field(default_factory=dict)  # table -> files (to be) deleted

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.files.values())


def vacuum_lake(lake: Path, *, retain_hours: int = DEFAULT_RETAIN_HOURS, apply: bool = False) -> VacuumReport:
    """Delete (with ``apply``; else list) the files of ``lake`` that no commit within ``retain_hours``
    needs; call with the lake's lock held."""
    if retain_hours < 0:
        msg = f"--retain {retain_hours}: hours must be 0 or more"
        raise ConfigError(msg)
    if storage.is_remote(lake):
        # No lock on S3: the transaction's pending note keeps commits out meanwhile (and takes over a
        # killed writer's, rolling it back); it commits nothing.
        with transaction(lake, app_id="pickeval lake vacuum"):
            return _vacuum_tables(lake, retain_hours=retain_hours, apply=apply)
    recover(lake, read_snapshot(lake))
    return _vacuum_tables(lake, retain_hours=retain_hours, apply=apply)


def _vacuum_tables(lake: Path, *, retain_hours: int, apply: bool) -> VacuumReport:
    report = VacuumReport(dry_run=not apply)
    for root in sorted(p for p in storage.list_folders(lake) if delta.has_log(p)):
        table = delta.open_table(root)
        found = table.vacuum(
            retention_hours=retain_hours, dry_run=not apply, enforce_retention_duration=False, full=True
        )
        if found:
            report.files[root.name] = sorted(found)
    return report


@dataclass(frozen=True)
class LakeVersion:
    version: int
    when: datetime
    operation: str  # the application id of the commit (``pickeval ingest``, ...)


def history(lake: Path) -> list[LakeVersion]:
    """Every version of the lake (the manifest's commits), newest first."""
    root = lake / MANIFEST_TABLE
    if not delta.has_log(root):
        return []
    out = []
    for info in delta.open_table(root).history():
        operation = str(info.get("pickeval.operation") or info.get("operation") or "")
        when = datetime.fromtimestamp(int(info.get("timestamp", 0)) / 1000, tz=UTC)
        out.append(LakeVersion(int(info["version"]), when, operation))
    return out
