"""One lake table as a Delta table: its log read and committed with delta-rs (`deltalake`).

pickeval writes the Parquet files itself (its layouts, codecs and format metadata); this module only
records them in the table's ``_delta_log``: `add_action` and `remove_action` describe a file, `commit`
writes one Delta commit of both kinds (creating the table on its first commit), `open_table` reads
the log at a version. Table paths are relative to the table folder and are the files' real names on
disk, percent-encoded partition folders included; delta-rs escapes them once more in the log.

The Delta schema is the files' schema with the partition columns appended and timestamps at
microseconds: Delta's ``timestamp`` type, which Spark, Trino, polars and pyarrow all read (the
nanosecond table feature is read by few engines). The files keep nanoseconds, and every stamp column
has an exact ``*_ns`` integer beside it.
"""

from __future__ import annotations

import json
import time
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote

import pyarrow as pa
import pyarrow.parquet as pq
from deltalake import DeltaTable, Field, Schema
from deltalake.exceptions import DeltaError, TableNotFoundError
from deltalake.transaction import (
    AddAction,
    CommitProperties,
    PostCommitHookProperties,
    RemoveAction,
    Transaction,
    create_table_with_add_actions,
)

from pickeval.errors import LakeError
from pickeval.lake import storage
from pickeval.lake.durable import fsync_file, fsync_folder
from pickeval.lake.layout import Partition
from pickeval.schemas.lake import PARTITION_COLUMNS

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from pathlib import Path

__all__ = [
    "CHECKPOINT_INTERVAL",
    "LOG_FOLDER",
    "DamagedLogError",
    "add_action",
    "add_action_of",
    "commit",
    "delta_schema",
    "has_log",
    "latest_table",
    "log_entry",
    "open_table",
    "relative_files",
    "remove_action",
    "sync_entries",
    "table_at",
]

LOG_FOLDER = "_delta_log"
CHECKPOINT_INTERVAL = 50
"""Commits between two Delta checkpoints: opening a table replays at most this many JSON entries."""
_CONFIGURATION = {"delta.checkpointInterval": str(CHECKPOINT_INTERVAL)}


class DamagedLogError(LakeError):
    """A table's Delta log cannot be read (a damaged or missing log entry)."""


def has_log(root: Path) -> bool:
    """Whether the table folder ``root`` holds a Delta log."""
    return storage.is_dir(root / LOG_FOLDER)


def delta_schema(schema: pa.Schema, *, partitioned: bool) -> pa.Schema:
    """The Delta table schema of files of ``schema`` (see the module docstring)."""
    fields = [
        pa.field(f.name, pa.timestamp("us", tz="UTC"), f.nullable) if pa.types.is_timestamp(f.type) else f
        for f in schema
        if f.name not in PARTITION_COLUMNS
    ]
    fields = [f.remove_metadata() for f in fields]
    if partitioned:
        fields += [pa.field(c, pa.string()) for c in PARTITION_COLUMNS]
    return pa.schema(fields)


_LATEST: dict[str, tuple[tuple[int, int, int], DeltaTable]] = {}
"""Tables opened at their latest version in this process, brought up to date on each use: reading
a log from its last checkpoint again for every commit cost more than the commit itself."""


def _identity(root: Path) -> tuple[int, int, int]:
    """Which log this is: a table removed and created again at the same path is another one (on S3,
    where a prefix has no identity, the cached table's own update notices a log that went back)."""
    if storage.is_remote(root):
        return 0, 0, 0
    folder = (root / LOG_FOLDER).stat()
    try:
        first = log_entry(root, 0).stat().st_mtime_ns
    except FileNotFoundError:  # only checkpoints left of the first commits
        first = 0
    return folder.st_dev, folder.st_ino, first


def latest_table(root: Path, *, known_version: int | None = None) -> DeltaTable:
    """The Delta table at ``root`` at its latest version (see `_LATEST`). ``known_version``: the
    version the caller read as the latest moments ago, holding the lake's lock; a cached table at
    it is taken as it is, without listing the log again (`commit` checks the version it makes)."""
    key = str(root)
    try:
        identity = _identity(root)
    except FileNotFoundError:
        return open_table(root)  # no log: the error names it
    cached = _LATEST.get(key)
    if cached is not None and cached[0] == identity:
        if known_version is not None and cached[1].version() == known_version:
            return cached[1]
        try:
            cached[1].update_incremental()
        except (DeltaError, OSError):  # damaged since: open it afresh, which names the damage
            pass
        else:
            return cached[1]
    _LATEST.pop(key, None)
    table = open_table(root)
    _LATEST[key] = (identity, table)
    return table


def table_at(root: Path, version: int) -> DeltaTable:
    """The Delta table at ``root`` as of ``version``: the cached latest table when it is at that
    version (a commit brings it there anyway; opening the log afresh cost more than a commit),
    else the log read at that version. On S3, where a prefix has no identity to tell a log made
    again at the same place, the log is read at that version."""
    if storage.is_remote(root):
        return open_table(root, version)
    cached = _LATEST.get(str(root))
    try:
        same = cached is not None and cached[0] == _identity(root)
    except FileNotFoundError:
        same = False
    if cached is not None and same and cached[1].version() == version:
        return cached[1]
    if cached is None or not same or cached[1].version() < version:
        latest = latest_table(root)
        if latest.version() == version:
            return latest
    return open_table(root, version)


def open_table(root: Path, version: int | None = None) -> DeltaTable:
    """The Delta table at ``root`` as of ``version`` (default: its latest); `DamagedLogError` naming
    the log and the repair when it cannot be read."""
    try:
        return DeltaTable(storage.uri(root), version=version, storage_options=storage.delta_options(root))
    except TableNotFoundError as err:
        msg = (
            f"{root / LOG_FOLDER}: no Delta log (version {version}) where the lake's manifest records one; "
            "run `pickeval lake check --lake LAKE` to see what is missing"
        )
        raise DamagedLogError(msg) from err
    except (DeltaError, OSError, ValueError) as err:
        msg = (
            f"{root / LOG_FOLDER}: the Delta log cannot be read at version {version} ({_first_line(err)}); "
            "run `pickeval lake check --lake LAKE` to see what is damaged"
        )
        raise DamagedLogError(msg) from err


def relative_files(table: DeltaTable) -> list[str]:
    """The data files of ``table`` at its loaded version, as paths relative to its folder (the names
    on disk, whatever the folder was called when opened)."""
    root = table.table_uri.rstrip("/") + "/"
    prefix = unquote(root.removeprefix("file://"))
    return [uri.removeprefix(prefix) for uri in table.file_uris()]


def _first_line(err: BaseException) -> str:
    """delta-rs errors carry a Rust backtrace after their first line."""
    return (str(err).splitlines() or [type(err).__name__])[0].strip()


def _relative(root: Path, path: Path) -> str:
    return path.relative_to(root).as_posix()


def _partition_values(root: Path, path: Path, *, partitioned: bool) -> dict[str, str | None]:
    if not partitioned:
        return {}
    partition = Partition.of_file(path.relative_to(root))
    return {"cell_id": partition.cell_id, "date": partition.date}


def add_action(root: Path, path: Path, *, partitioned: bool, rows: int | None = None) -> AddAction:
    """The add action of the finished file ``path`` inside the table folder ``root`` (its row count
    ``rows``, default from the footer, so engines can count without opening it)."""
    size, mtime_ns = storage.file_stat(path)
    if rows is None:
        with storage.open_input(path) as handle:
            rows = pq.read_metadata(handle).num_rows
    return AddAction(
        path=_relative(root, path),
        size=size,
        partition_values=_partition_values(root, path, partitioned=partitioned),
        modification_time=mtime_ns // 1_000_000,
        data_change=True,
        stats=json.dumps({"numRecords": rows}),
    )


def add_action_of(
    root: Path, path: Path, *, size: int, rows: int, modified_ms: int, partitioned: bool
) -> AddAction:
    """The add action of the file ``path`` whose size and row count its writer reported (a worker
    that uploaded it to S3): no request to the store."""
    return AddAction(
        path=_relative(root, path),
        size=size,
        partition_values=_partition_values(root, path, partitioned=partitioned),
        modification_time=modified_ms,
        data_change=True,
        stats=json.dumps({"numRecords": rows}),
    )


def remove_action(root: Path, path: Path, *, partitioned: bool) -> RemoveAction:
    """The remove action of the committed file ``path`` (the file stays on disk for older snapshots
    until ``pickeval lake vacuum``)."""
    return RemoveAction(
        path=_relative(root, path),
        data_change=True,
        deletion_timestamp=time.time_ns() // 1_000_000,
        partition_values=_partition_values(root, path, partitioned=partitioned),
    )


def commit(
    root: Path,
    actions: Sequence[AddAction | RemoveAction],
    *,
    schema: pa.Schema,
    partitioned: bool,
    app_id: str,
    app_version: int,
    metadata: Mapping[str, Any],
    known_version: int | None = None,
    sync: bool = True,
) -> int:
    """One Delta commit of ``actions`` to the table at ``root``; returns the table's new version.

    The commit carries the application transaction ``(app_id, app_version)``: when the write raised
    although it reached the log (a lost reply of the storage), the retry finds it there and does not
    commit twice. ``known_version``: see `latest_table`. ``sync`` False leaves the new log entry's
    fsync to the caller (`sync_entries`, one batch before the manifest's commit).
    """
    schema = delta_schema(schema, partitioned=partitioned)
    properties = CommitProperties(
        custom_metadata=dict(metadata), app_transactions=[Transaction(app_id, app_version)]
    )
    partition_by = list(PARTITION_COLUMNS) if partitioned else []
    hooks = PostCommitHookProperties(create_checkpoint=True, cleanup_expired_logs=False)
    if not has_log(root):
        if any(isinstance(a, RemoveAction) for a in actions):
            msg = f"{root}: cannot remove files from a table that has no Delta log yet"
            raise LakeError(msg)
        create_table_with_add_actions(
            storage.uri(root),
            Schema.from_arrow(schema),
            [a for a in actions if isinstance(a, AddAction)],
            mode="error",
            partition_by=partition_by,
            configuration=_CONFIGURATION,
            commit_properties=properties,
            post_commithook_properties=hooks,
            storage_options=storage.delta_options(root),
        )
        if sync:
            _sync_entry(root, 0)
        return 0
    table = latest_table(root, known_version=known_version)
    known = _arrow_schema(table)
    new = [f for f in schema if f.name not in known.names]
    if new:  # files of a new feature set bring columns: the table gains them (older files read null)
        table.alter.add_columns([Field.from_arrow(f.with_nullable(True)) for f in new])
        table = latest_table(root)
        _sync_entry(root, table.version())
        known = _arrow_schema(table)
    schema = known
    base = table.version()
    for attempt in range(2):
        try:
            table.create_write_transaction(
                list(actions),
                mode="append",
                schema=schema,
                partition_by=partition_by,
                commit_properties=properties,
                post_commithook_properties=hooks,
            )
            # One writer at a time (the lake's lock): the commit made is the next version. The cached
            # table catches up on its next use.
            made = base + 1 if known_version is None else _made(root, base + 1, app_id, app_version)
            if sync:
                _sync_entry(root, made)
            return made
        except (DeltaError, OSError) as err:
            _LATEST.pop(str(root), None)
            table = open_table(root)
            if table.version() > base and table.transaction_version(app_id) == app_version:
                return table.version()  # the failed-looking write reached the log: committed once
            if attempt:
                msg = (
                    f"{root}: the Delta commit failed ({_first_line(err)}); the lake keeps its last "
                    "snapshot: run again"
                )
                raise LakeError(msg) from err
    raise AssertionError  # pragma: no cover (the loop returns or raises)


def log_entry(root: Path, version: int) -> Path:
    """The JSON file of commit ``version`` in the table's log."""
    return root / LOG_FOLDER / f"{version:020d}.json"


def _made(root: Path, first: int, app_id: str, app_version: int) -> int:
    """The version of this commit, from ``first`` on: a table taken as current (``known_version``)
    that another writer had moved on puts it later (delta-rs commits an append after the others);
    `LakeError` when no entry holds its transaction."""
    version = first
    while storage.is_file(entry := log_entry(root, version)):
        lines = storage.read_bytes(entry).decode().splitlines()
        txns = [json.loads(line).get("txn") or {} for line in lines if '"txn"' in line]
        if any(t.get("appId") == app_id and t.get("version") == app_version for t in txns):
            return version
        version += 1
    _LATEST.pop(str(root), None)
    msg = (
        f"{root}: the commit of {app_id!r} is in no log entry from {first} on; run `pickeval lake "
        "check --lake LAKE`, then run again"
    )
    raise LakeError(msg)


def sync_entries(entries: Sequence[tuple[Path, int]]) -> None:
    """Make the commits ``(table folder, version)`` durable in one batch: every entry's data, then
    every log folder, so that the file system writes its journal once for all of them (an S3 PUT
    is durable when it returns)."""
    entries = [(root, version) for root, version in entries if not storage.is_remote(root)]
    for root, version in entries:
        fsync_file(log_entry(root, version))
    for folder in dict.fromkeys(root / LOG_FOLDER for root, _ in entries):
        fsync_folder(folder)


def _sync_entry(root: Path, version: int) -> None:
    """Make commit ``version`` durable: delta-rs renames the entry into place but does not fsync it,
    and the manifest's commit must not reach the disk before the tables' commits it records. An S3
    PUT is durable when it returns."""
    if storage.is_remote(root):
        return
    fsync_file(log_entry(root, version))
    fsync_folder(root / LOG_FOLDER)


def _arrow_schema(table: DeltaTable) -> pa.Schema:
    return pa.schema(table.schema().to_arrow())
