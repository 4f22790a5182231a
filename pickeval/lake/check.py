"""Finding damaged lake files, and setting them aside (``pickeval lake check`` / ``repair``).

A damaged file is one pickeval cannot read back: a truncated or overwritten Parquet file, a file of
another format version, a data page that does not decode (``deep`` reads every page, not only the
footers). ``repair`` moves each damaged file to ``<lake>/_damaged/<its lake path>`` (nothing is
deleted) and, for an ingest part file, marks its source ``damaged`` in the manifest: the source's
other files are then no longer committed, and the caller re-ingests the source from the path the
manifest recorded, where it still exists. A damaged ``features`` or ``crops`` file costs only the
rows in it: the next ``pickeval features`` computes them again.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path

from pickeval.errors import LakeError
from pickeval.lake.layout import DAMAGED, MANIFEST_FILE, STAGING, partition_folders, source_of
from pickeval.lake.manifest import COMMITTED, Manifest
from pickeval.lake.manifest import DAMAGED as DAMAGED_STATUS
from pickeval.lake.parquet import open_file


@dataclass(frozen=True)
class DamagedFile:
    path: Path  # relative to the lake
    reason: str
    source_id: str | None  # the ingested source it belongs to; None for features, crops, ...


@dataclass
class LakeCheckReport:
    files_checked: int = 0
    damaged: list[DamagedFile] = field(default_factory=list)
    moved: list[Path] = field(default_factory=list)  # where repair put the damaged files
    sources_to_reingest: dict[str, str] = field(default_factory=dict)  # source id -> its recorded path
    sources_missing: dict[str, str] = field(default_factory=dict)  # ... whose path no longer exists

    @property
    def ok(self) -> bool:
        return not self.damaged


def _tables(lake: Path) -> list[str]:
    return sorted(
        p.name
        for p in lake.iterdir()
        if p.is_dir() and not p.name.startswith((".", "_")) and p.name != STAGING
    )


def _problem(path: Path, *, deep: bool) -> str | None:
    try:
        pf = open_file(path)
        if deep:
            for group in range(pf.num_row_groups):
                pf.read_row_group(group, use_threads=False)
    except LakeError as err:
        return str(err).partition("; run `pickeval lake check")[0]
    except Exception as err:  # a decoder error of a damaged page: any exception means unreadable
        return f"{path}: {type(err).__name__}: {err}"
    return None


def check_lake(lake: Path, *, deep: bool = False) -> LakeCheckReport:
    """Every data file of every table, and the manifest, read back (footers; all pages with ``deep``)."""
    report = LakeCheckReport()
    manifest_path = lake / MANIFEST_FILE
    if manifest_path.exists():
        report.files_checked += 1
        problem = _problem(manifest_path, deep=True)
        if problem is not None:
            report.damaged.append(DamagedFile(manifest_path.relative_to(lake), problem, None))
    for table in _tables(lake):
        for folder in partition_folders(lake, table):
            for path in sorted(p for p in folder.iterdir() if p.suffix == ".parquet"):
                if path.name.startswith((".", "_")):
                    continue
                report.files_checked += 1
                problem = _problem(path, deep=deep)
                if problem is not None:
                    report.damaged.append(DamagedFile(path.relative_to(lake), problem, source_of(path)))
    return report


def repair_lake(lake: Path, *, deep: bool = False) -> LakeCheckReport:
    """Set damaged files aside and mark their sources damaged; call with the lake's lock held.

    The manifest itself cannot be repaired in place: a damaged manifest raises `LakeError` with the
    way out (a new lake from the logs).
    """
    report = check_lake(lake, deep=deep)
    if any(d.path == Path(MANIFEST_FILE) for d in report.damaged):
        msg = (
            f"{lake / MANIFEST_FILE}: the manifest is damaged, so the lake's commit record is lost; "
            "re-ingest the logs into a new lake (`pickeval ingest LOGS --lake NEW_LAKE`)"
        )
        raise LakeError(msg)
    manifest = Manifest.load(lake)
    damaged_sources = {d.source_id for d in report.damaged if d.source_id is not None}
    for item in report.damaged:
        target = lake / DAMAGED / item.path
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(lake / item.path, target)
        report.moved.append(target)
    entries = []
    for entry in manifest.entries:
        if entry.source_id in damaged_sources and entry.status in COMMITTED:
            reason = f"part files found damaged and moved to {DAMAGED}/; re-ingest {entry.path}"
            entries.append(replace(entry, status=DAMAGED_STATUS, message=reason))
            found = report.sources_to_reingest if _source_exists(entry.path) else report.sources_missing
            found[entry.source_id] = entry.path
        else:
            entries.append(entry)
    if damaged_sources:
        Manifest(entries).save(lake)
    return report


def _source_exists(recorded: str) -> bool:
    path = Path(recorded)
    if "*" in path.name:  # a split ROS 1 source is recorded as "<dir>/<prefix>_*.bag"
        return any(path.parent.glob(path.name))
    return path.exists()
