"""Finding damaged lake files, and setting them aside (``pickeval lake check`` / ``repair``).

What is checked is what the latest snapshot reads: every table's Delta log at the version the
manifest recorded, and every data file it lists. A damaged file is one pickeval cannot read back: a
truncated or overwritten Parquet file, a file of another format version, a data page that does not
decode (``deep`` reads every page, not only the footers), or a file the log lists that is missing. A
table whose log cannot be read at its recorded version is named with its log folder.
``repair`` moves each damaged file to ``<lake>/_damaged/<its lake path>`` (nothing is deleted) and
commits one transaction: the damaged files, and every other file of an ingested source one of them
belonged to, leave their tables, and those sources are marked ``damaged`` in the manifest; the caller
re-ingests them from the paths the manifest recorded, where they still exist. A damaged ``features``
or ``crops`` file costs only the rows in it: the next ``pickeval features`` computes them again.

A lake on S3 is checked and repaired the same way, through `pickeval.lake.storage`: each table's
objects are listed once (a file the log lists and the listing lacks is missing), every footer is read
with a ranged GET, and a damaged file is set aside by a copy to ``_damaged/`` and the delete of the
original (S3 has no rename). The repair's transaction holds the lake meanwhile (on S3 its pending
note, `pickeval.lake.transaction`): the check is redone under it when another run committed since.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from pickeval.errors import LakeError
from pickeval.lake import delta, storage
from pickeval.lake.layout import DAMAGED, is_data_name, source_of
from pickeval.lake.manifest import COMMITTED
from pickeval.lake.manifest import DAMAGED as DAMAGED_STATUS
from pickeval.lake.parquet import open_file
from pickeval.lake.snapshot import MANIFEST_TABLE, Snapshot, read_snapshot
from pickeval.lake.transaction import Transaction, transaction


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
    version: int | None = None  # the lake version checked

    @property
    def ok(self) -> bool:
        return not self.damaged


def _tables(lake: Path, snapshot: Snapshot) -> list[str]:
    found = {p.name for p in storage.list_folders(lake) if not p.name.startswith((".", "_"))}
    return sorted((found | set(snapshot.table_versions)) - {MANIFEST_TABLE})


def _problem(path: Path, *, present: set[Path], deep: bool) -> str | None:
    if path not in present:
        return f"{storage.uri(path)}: missing, though the table's Delta log lists it"
    try:
        pf = open_file(path)
        if deep:
            for group in range(pf.num_row_groups):
                pf.read_row_group(group, use_threads=False)
    except LakeError as err:
        return str(err).partition("; run `pickeval lake check")[0]
    except Exception as err:  # a decoder error of a damaged page: any exception means unreadable
        return f"{storage.uri(path)}: {type(err).__name__}: {err}"
    return None


def _is_partition_file(root: Path, path: Path) -> bool:
    """A data file in a ``cell_id=*/date=*`` folder of the table folder ``root`` (not hidden)."""
    parts = path.relative_to(root).parts
    return (
        len(parts) == 3
        and parts[0].startswith("cell_id=")
        and parts[1].startswith("date=")
        and is_data_name(parts[2])
    )


def _files(
    lake: Path, snapshot: Snapshot, table: str, report: LakeCheckReport
) -> tuple[list[Path], set[Path]]:
    """The files the snapshot lists for ``table``, and the files the store holds under its folder (one
    listing: on S3 one request per thousand objects, not one per file); a log that cannot be read is
    reported instead."""
    root = lake / table
    present = set(storage.list_files(root, recursive=True))
    if table in snapshot.table_versions and present:
        try:
            return snapshot.files(table), present
        except delta.DamagedLogError as err:
            reason = str(err).partition("; run `pickeval lake check")[0]
            report.damaged.append(DamagedFile(Path(table) / delta.LOG_FOLDER, reason, None))
            return [], present
    if delta.has_log(root):
        return [], present  # committed by no snapshot yet: nothing reads it
    # a table written without a Delta log: every data file counts
    return sorted(p for p in present if _is_partition_file(root, p)), present


def check_lake(lake: Path, *, deep: bool = False) -> LakeCheckReport:
    """Every table's log and every file of the latest snapshot read back (footers; all pages with
    ``deep``); the manifest's log and file too. On local disk or S3 alike."""
    try:
        snapshot = read_snapshot(lake)
    except delta.DamagedLogError as err:
        reason = str(err).partition("; run `pickeval lake check")[0]
        return LakeCheckReport(damaged=[DamagedFile(Path(MANIFEST_TABLE) / delta.LOG_FOLDER, reason, None)])
    except LakeError as err:  # the manifest's file
        return LakeCheckReport(damaged=[DamagedFile(Path(MANIFEST_TABLE), str(err), None)])
    return _check_snapshot(lake, snapshot, deep=deep)


def _check_snapshot(lake: Path, snapshot: Snapshot, *, deep: bool) -> LakeCheckReport:
    report = LakeCheckReport(version=snapshot.version)
    report.files_checked += snapshot.version is not None
    for table in _tables(lake, snapshot):
        files, present = _files(lake, snapshot, table, report)
        for path in files:
            report.files_checked += 1
            problem = _problem(path, present=present, deep=deep)
            if problem is not None:
                report.damaged.append(DamagedFile(path.relative_to(lake), problem, source_of(path)))
    return report


def _refuse_lost_logs(lake: Path, report: LakeCheckReport) -> None:
    """A damaged manifest or Delta log cannot be repaired in place: `LakeError` with the way out."""
    logs = [d for d in report.damaged if d.path.name == delta.LOG_FOLDER or d.path == Path(MANIFEST_TABLE)]
    if logs:
        msg = (
            f"{storage.uri(lake / logs[0].path)}: {logs[0].reason}; the commit record of that table is "
            "lost: re-ingest the logs into a new lake (`pickeval ingest LOGS --lake NEW_LAKE`)"
        )
        raise LakeError(msg)


def repair_lake(lake: Path, *, deep: bool = False) -> LakeCheckReport:
    """Set damaged files aside, drop them and their sources' files from the lake, mark those sources
    damaged; call with the lake's lock held (on S3 the repair's own transaction holds the lake).

    A damaged manifest or Delta log cannot be repaired in place: it raises `LakeError` with the way
    out (a new lake from the logs).
    """
    report = check_lake(lake, deep=deep)
    _refuse_lost_logs(lake, report)
    if report.ok:
        return report
    with transaction(lake, app_id="pickeval lake repair") as tx:
        if tx.base.version != report.version:  # another run committed since the check (S3)
            report = _check_snapshot(lake, tx.base, deep=deep)
            _refuse_lost_logs(lake, report)
        _set_aside(lake, tx, report)
    return report


def _set_aside(lake: Path, tx: Transaction, report: LakeCheckReport) -> None:
    snapshot = tx.base
    damaged_sources = {d.source_id for d in report.damaged if d.source_id is not None}
    for table in sorted(snapshot.table_versions):
        if table == MANIFEST_TABLE or not delta.has_log(lake / table):
            continue
        damaged_here = {lake / d.path for d in report.damaged if d.path.parts[0] == table}
        gone = [p for p in snapshot.files(table) if p in damaged_here or source_of(p) in damaged_sources]
        if gone:
            tx.remove(table, gone)
    for item in report.damaged:
        if storage.exists(lake / item.path):
            target = lake / DAMAGED / item.path
            storage.move(lake / item.path, target)
            report.moved.append(target)
    entries = []
    for entry in tx.manifest.entries:
        if entry.source_id in damaged_sources and entry.status in COMMITTED:
            reason = f"part files found damaged and moved to {DAMAGED}/; re-ingest {entry.path}"
            entries.append(replace(entry, status=DAMAGED_STATUS, message=reason))
            found = report.sources_to_reingest if _source_exists(entry.path) else report.sources_missing
            found[entry.source_id] = entry.path
        else:
            entries.append(entry)
    tx.manifest.entries = entries


def _source_exists(recorded: str) -> bool:
    path = Path(recorded)
    if storage.is_remote(path):  # an object, or a bag directory's prefix
        return storage.exists(path)
    if "*" in path.name:  # a split ROS 1 source is recorded as "<dir>/<prefix>_*.bag"
        return any(path.parent.glob(path.name))
    return path.exists()
