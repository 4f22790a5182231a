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
    "commit",
    "delta_schema",
    "has_log",
    "latest_table",
    "log_entry",
    "open_table",
    "relative_files",
    "remove_action",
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


def latest_table(root: Path) -> DeltaTable:
    """The Delta table at ``root`` at its latest version (see `_LATEST`)."""
    key = str(root)
    try:
        identity = _identity(root)
    except FileNotFoundError:
        return open_table(root)  # no log: the error names it
    cached = _LATEST.get(key)
    if cached is not None and cached[0] == identity:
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


def add_action(root: Path, path: Path, *, partitioned: bool) -> AddAction:
    """The add action of the finished file ``path`` inside the table folder ``root`` (its row count
    from the footer, so engines can count without opening it)."""
    size, mtime_ns = storage.file_stat(path)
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
) -> int:
    """One Delta commit of ``actions`` to the table at ``root``; returns the table's new version.

    The commit carries the application transaction ``(app_id, app_version)``: when the write raised
    although it reached the log (a lost reply of the storage), the retry finds it there and does not
    commit twice.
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
        _sync_entry(root, 0)
        return 0
    table = latest_table(root)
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
            _sync_entry(root, base + 1)
            return base + 1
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
