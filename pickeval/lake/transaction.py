"""The one way anything is committed to a lake: a transaction of file adds and removes.

>>> with lake.transaction(app_id="pickeval ingest") as tx:
...     tx.add("picks", [path_of_a_finished_file])
...     tx.remove("picks", [path_of_a_replaced_file])
...     tx.manifest.record(entry)

The writer writes its Parquet files first, whole, under names no committed file has; the transaction
then commits them: one Delta commit per table changed, then one of the manifest (`pickeval.lake.snapshot`)
recording every table's new version. Order and what a kill leaves:

1. ``<lake>/_pending.json`` is written (durably): the tables about to be committed;
2. each table's Delta commit (an engine reading that table alone sees it from now on);
3. the manifest's Delta commit: the commit point for pickeval's readers, who read snapshots;
4. the pending note is deleted.

A kill before 3 leaves table commits that no manifest records: the next transaction finds the note and
rolls those tables back (a Delta commit that restores their files as the manifest recorded them)
before it commits anything, so a snapshot is always whole. A kill after 3 leaves only the note.
Removed files stay on disk for older snapshots until ``pickeval lake vacuum``. Writers hold the lake's
lock (`Lake.lock`): one transaction at a time.

On S3 there is no lock to hold and no rename: the pending note is the lock. A transaction begins by
creating the note with a conditional PUT (`storage.put_if_absent`; of writers racing for it exactly
one wins), reads the latest snapshot only then, and deletes the note after its manifest commit. A
writer that finds the note waits for it (``wait_s``, `WAIT_S`) and then commits on the newer
snapshot. A killed writer's note is taken over: at once when it names a process of this machine that
is gone, else once its lease ran out (``lease_s``, `LEASE_S`, written into the note by its writer).
Taking over is itself a conditional write: the note is replaced by the taker's own only if it still
is the version read (``If-Match`` its ETag), so of writers that find one expired note at once exactly
one takes it over, rolls back the tables it names (as above) and goes on holding the lake; the others
wait for that one. Every later rewrite and the delete of a note are conditional on its ETag too, so a
writer whose note was taken over (one stalled past its lease) cannot overwrite or delete the new
holder's; and before each of its commits a writer renews its lease once half of it is gone (a
conditional rewrite: no request in the usual case), so one that stalled past its lease stops with
`LakeLockedError` before its next commit, whose earlier table commits the taker rolled back. (What
no lease fences is a stall inside one Delta commit's own request: keep ``lease_s`` far above a
commit's duration, well under a second.) So runs on many machines commit one after another, each on
the snapshot the previous one made, and a table version that a manifest records never holds another
run's commit.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import time
import uuid
from dataclasses import dataclass
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.parquet as pq

from pickeval._version import __version__
from pickeval.errors import ConfigError, LakeError, LakeLockedError
from pickeval.lake import delta, storage
from pickeval.lake.durable import commit_rename, make_folder
from pickeval.lake.manifest import Manifest
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.snapshot import MANIFEST_TABLE, TABLE_VERSIONS_KEY, Snapshot, read_snapshot
from pickeval.schemas.lake import MANIFEST, with_format_version
from pickeval.schemas.version import LAKE_FORMAT_KEY, LAKE_FORMAT_VERSION

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator
    from pathlib import Path

    from deltalake.transaction import AddAction, RemoveAction

    from pickeval.lake.layout import Partition

__all__ = [
    "PENDING_FILE",
    "UNREADABLE_NOTE",
    "Transaction",
    "new_file",
    "recover",
    "remove_temporaries",
    "transaction",
    "upload_new_file",
    "write_new_file",
]

PENDING_FILE = "_pending.json"
LEASE_S = 300.0
"""How long an S3 lake's pending note holds the lake: a transaction's commits take well under a
second; a note older than this is a killed writer's and is taken over."""
WAIT_S = 120.0
"""How long a transaction on S3 waits for another run's pending note before `LakeLockedError`."""
UNREADABLE_NOTE = "an unreadable note"
"""`Transaction.took_over` of a transaction that took over a note without a token (no JSON object)."""
_MANIFEST_LAYOUT = WriteLayout(compression_level=3)


class Transaction:
    """Adds and removes of files per table, and the manifest's new rows, committed together by
    `transaction` (see the module docstring)."""

    def __init__(self, lake: Path, base: Snapshot, *, app_id: str, note: _Note | None = None) -> None:
        self.lake = lake
        self._note = note  # on S3: the pending note this transaction holds (`_claim`)
        self.base = base
        self.app_id = app_id
        self.manifest = Manifest(list(base.manifest.entries))
        self._adds: dict[str, list[Path]] = {}
        self._reported: dict[Path, AddAction] = {}  # files whose writer reported size and rows
        self._removes: dict[str, list[Path]] = {}
        self._schemas: dict[str, pa.Schema] = {}
        self._rows: dict[Path, int] = {}  # each added file's row count, from its one footer read
        self._manifest_path: Path | None = None
        self.snapshot: Snapshot | None = None
        """The snapshot committed, once `commit` returned."""

    @property
    def took_over(self) -> str | None:
        """On S3: the token of the abandoned note this transaction took over (whose table commits
        it rolled back before its own; `UNREADABLE_NOTE` for a note without one); None when it found
        the lake free."""
        if self._note is None:
            return None
        token = self._note.body.get("took_over")
        return token if isinstance(token, str) else None

    @property
    def version(self) -> int:
        """The lake version this transaction makes."""
        return 0 if self.base.version is None else self.base.version + 1

    def add(self, table: str, files: Iterable[Path], *, schema: pa.Schema | None = None) -> None:
        """Commit the finished files ``files`` (inside ``<lake>/<table>/``) to ``table``; ``schema``
        (default: each file's own) gives the table its columns (new ones are added to it)."""
        root = self.lake / table
        for path in files:
            if not path.is_relative_to(root) or not storage.is_file(path):
                msg = f"{path}: not a file of table {table!r} ({root}); write it there before adding it"
                raise LakeError(msg)
            self._adds.setdefault(table, []).append(path)
            footer = _footer(path)
            self._rows[path] = footer.num_rows
            found = schema if schema is not None else footer.schema.to_arrow_schema()
            known = self._schemas.get(table)
            if known is None:
                self._schemas[table] = found
            elif found.names != known.names:  # files of another feature set: the table holds both
                self._schemas[table] = pa.unify_schemas([known, found], promote_options="permissive")

    def add_reported(
        self, table: str, path: Path, *, size: int, rows: int, modified_ms: int, schema: pa.Schema
    ) -> None:
        """Commit the finished file ``path`` of ``table`` whose writer reported its size and rows (a
        worker that uploaded it to S3): added without a request to the store."""
        root = self.lake / table
        if not path.is_relative_to(root):
            msg = f"{path}: not a file of table {table!r} ({root}); write it there before adding it"
            raise LakeError(msg)
        self._reported[path] = delta.add_action_of(
            root, path, size=size, rows=rows, modified_ms=modified_ms, partitioned=True
        )
        self._adds.setdefault(table, []).append(path)
        known = self._schemas.get(table)
        if known is None:
            self._schemas[table] = schema
        elif schema.names != known.names:
            self._schemas[table] = pa.unify_schemas([known, schema], promote_options="permissive")

    def move_in(self, table: str, staged: Path, target: Path) -> Path:
        """Move the finished file ``staged`` (in the lake's staging folder) to ``target`` in ``table``'s
        folder, durably (`commit_rename`), and add it; returns where it went.

        On S3 the file is uploaded to a write-once name beside ``target`` (`write_once`): no upload
        ever replaces an object that an older snapshot lists."""
        if storage.is_remote(target):
            target = write_once(target)
            storage.upload(staged, target)
        else:
            make_folder(target.parent)
            commit_rename(staged, target)
        self.add(table, [target])
        return target

    def remove(self, table: str, files: Iterable[Path]) -> None:
        """Drop ``files`` (committed files of ``table``) from the table; they stay on disk for older
        snapshots until a vacuum."""
        committed = set(self.base.files(table))
        for path in files:
            if path not in committed:
                msg = f"{path}: not a committed file of table {table!r}; only committed files are removed"
                raise LakeError(msg)
            self._removes.setdefault(table, []).append(path)

    def changed_tables(self) -> list[str]:
        return sorted(set(self._adds) | set(self._removes))

    def commit(self) -> Snapshot:
        """Commit every table changed, then the manifest; returns the new snapshot (the base one when
        nothing changed)."""
        tables = self.changed_tables()
        if not tables and self.manifest.entries == self.base.manifest.entries:
            return self.base
        pending = self.lake / PENDING_FILE
        if tables:  # a commit of the manifest alone is one Delta commit: nothing to roll back
            if self._note is not None:  # S3: rewritten only while it is still this transaction's
                self._note.rewrite({**self._note.body, "base": self.base.version, "tables": tables})
            else:
                _write_note(pending, {**_note_body(self.app_id), "base": self.base.version, "tables": tables})
        versions = dict(self.base.table_versions)
        metadata = {"pickeval.operation": self.app_id, "pickeval.lake_version": self.version}
        for table in tables:
            self._hold()
            versions[table] = self._commit_table(table, metadata)
        # The tables' commits reach the disk before the manifest's, in one batch of fsyncs.
        delta.sync_entries([(self.lake / t, versions[t]) for t in tables])
        self._hold()
        self._commit_manifest(versions, metadata)
        if self._note is not None:
            self._note.delete()
        else:
            storage.remove(pending)
        return Snapshot(self.lake, self.version, versions, self.manifest, manifest_path=self._manifest_path)

    def _hold(self) -> None:
        if self._note is not None:
            self._note.hold()

    def _commit_table(self, table: str, metadata: dict[str, object]) -> int:
        root = self.lake / table
        actions: list[AddAction | RemoveAction] = [
            self._reported[p]
            if p in self._reported
            else delta.add_action(root, p, partitioned=True, rows=self._rows[p])
            for p in self._adds.get(table, [])
        ]
        actions += [delta.remove_action(root, p, partitioned=True) for p in self._removes.get(table, [])]
        # The version the base snapshot read: a table cached there (its files listed for a remove)
        # needs no second read of its log.
        known = self.base.table_versions.get(table)
        schema = self._schemas.get(table)
        if schema is None:  # removes only: the table's schema stays
            schema = pa.schema(delta.latest_table(root, known_version=known).schema().to_arrow())
        return self._delta_commit(
            root, actions, schema, partitioned=True, metadata=metadata, known_version=known, sync=False
        )

    def _delta_commit(
        self,
        root: Path,
        actions: list[AddAction | RemoveAction],
        schema: pa.Schema,
        *,
        partitioned: bool,
        metadata: dict[str, object],
        known_version: int | None,
        sync: bool = True,
    ) -> int:
        """One Delta commit of this transaction, carrying its application transaction id."""
        return delta.commit(
            root,
            actions,
            schema=schema,
            partitioned=partitioned,
            app_id=self.app_id,
            app_version=self.version,
            metadata=metadata,
            known_version=known_version,
            sync=sync,
        )

    def _commit_manifest(self, versions: dict[str, int], metadata: dict[str, object]) -> None:
        root = self.lake / MANIFEST_TABLE
        schema = with_format_version(MANIFEST)
        schema = schema.with_metadata(
            {
                **(schema.metadata or {}),
                LAKE_FORMAT_KEY: str(LAKE_FORMAT_VERSION).encode(),
                TABLE_VERSIONS_KEY: json.dumps(versions, sort_keys=True).encode(),
                b"pickeval.version": __version__.encode(),
            }
        )
        rows = pa.Table.from_pylist([e.row() for e in self.manifest.entries], schema=schema)
        path = root / f"manifest-{self.version:08d}-{uuid.uuid4().hex[:8]}.parquet"
        write_atomic(rows, path, _MANIFEST_LAYOUT)
        self._manifest_path = path
        actions: list[AddAction | RemoveAction] = [delta.add_action(root, path, partitioned=False)]
        if self.base.manifest_path is not None:
            actions.append(delta.remove_action(root, self.base.manifest_path, partitioned=False))
        # The base snapshot read the manifest's log at its latest, under the lock, moments ago.
        made = self._delta_commit(
            root, actions, schema, partitioned=False, metadata=metadata, known_version=self.base.version
        )
        if made != self.version:
            msg = (
                f"{root}: the manifest reached version {made}, {self.version} expected: another writer "
                "committed at the same time; hold the lake's lock (`Lake.lock`) while committing"
            )
            raise LakeError(msg)


def _footer(path: Path) -> pq.FileMetaData:
    if not storage.is_remote(path):
        return pq.read_metadata(path)
    with storage.open_input(path) as handle:
        return pq.read_metadata(handle)


def write_once(path: Path) -> Path:
    """``<stem>-<token>.parquet`` beside ``path``: a name no file ever had (see `new_file`)."""
    return path.with_name(f"{path.stem}-{uuid.uuid4().hex[:12]}{path.suffix}")


def new_file(lake: Path, table: str, partition: Partition, stem: str) -> Path:
    """A write-once name for a new data file of ``table`` in ``partition``: ``<stem>-<token>.parquet``.

    No file is ever written over: a file an older snapshot lists keeps its bytes until a vacuum, and
    a file a killed run left is never the name of a new one."""
    return partition.path(lake, table) / f"{stem}-{uuid.uuid4().hex[:12]}.parquet"


def write_new_file(
    lake: Path, table: str, partition: Partition, stem: str, rows: pa.Table, layout: WriteLayout
) -> Path:
    """Write ``rows`` as a new data file of ``table`` (`new_file`, `write_atomic`); nobody reads it
    until a transaction adds it. Workers call this; the driver commits the paths they return."""
    path = new_file(lake, table, partition, stem)
    write_atomic(rows, path, layout)
    return path


def upload_new_file(local: Path, target: Path) -> Path:
    """Upload the finished local file ``local`` to a write-once name beside ``target`` in a lake on
    S3 (`write_once`); returns where it went. Nobody reads it until a transaction adds it: workers
    call this and return what the driver commits (`Transaction.add_reported`)."""
    path = write_once(target)
    storage.upload(local, path)
    return path


def remove_temporaries(lake: Path, tables: Iterable[str]) -> None:
    """Delete the hidden temporary files that a writer killed mid-write left in ``tables``' partition
    folders (never read: hidden names), and partition folders left empty. On S3 nothing is left: an
    upload cut short never becomes an object."""
    if storage.is_remote(lake):
        return
    for table in tables:
        for tmp in (lake / table).glob("cell_id=*/date=*/.*.tmp"):
            tmp.unlink(missing_ok=True)
        for folder in sorted((lake / table).glob("cell_id=*/date=*"), reverse=True):
            with contextlib.suppress(OSError):  # only empty partition folders go
                folder.rmdir()


def _note_body(app_id: str, lease_s: float = LEASE_S) -> dict[str, object]:
    return {
        "app_id": app_id,
        "token": uuid.uuid4().hex,
        "expires": time.time() + lease_s,
        "host": socket.gethostname(),
        "pid": os.getpid(),
    }


@dataclass
class _Note:
    """The pending note a transaction on S3 holds: its body and the ETag of the version it wrote
    last; every rewrite and the delete are conditional on that ETag (see the module docstring)."""

    path: Path
    body: dict[str, object]
    etag: str | None  # None once deleted
    lease_s: float

    def rewrite(self, body: dict[str, object]) -> None:
        etag = storage.put_if_match(self.path, _dumps(body), self.etag) if self.etag else None
        if etag is None:
            raise _lease_lost(self.path.parent, self.body)
        self.body, self.etag = body, etag

    def hold(self) -> None:
        """Before each commit: renew the lease once half of it is gone. The renewal is a conditional
        rewrite, so a writer that stalled past its lease (a note taken over meanwhile) stops here,
        before committing anything more; in the usual case this costs no request."""
        expires = self.body.get("expires")
        if isinstance(expires, (int, float)) and time.time() < expires - self.lease_s / 2:
            return
        self.rewrite({**self.body, "expires": time.time() + self.lease_s})

    def delete(self) -> None:
        if self.etag is not None:
            storage.remove_if_match(self.path, self.etag)
            self.etag = None


def _lease_lost(lake: Path, body: dict[str, object]) -> LakeLockedError:
    expires = body.get("expires")
    ago = time.time() - expires if isinstance(expires, (int, float)) else 0.0
    msg = (
        f"{storage.uri(lake)}: this run's pending note was taken over by another run (its lease ran out "
        f"{max(ago, 0):.0f} s ago: a stalled run, or a clock far off); nothing of this run was "
        "committed: run again"
    )
    return LakeLockedError(msg)


def _abandoned(note: dict[str, object] | None) -> bool:
    """Whether the writer of ``note`` is gone: its lease ran out, or it is a process of this machine
    that no longer runs. A note that is no JSON object holds nothing: abandoned."""
    if note is None:
        return True
    expires = note.get("expires")
    if not isinstance(expires, (int, float)) or expires < time.time():
        return True
    pid = note.get("pid")
    if note.get("host") != socket.gethostname() or not isinstance(pid, int):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except PermissionError:  # alive, someone else's
        return False
    return False


def _write_note(path: Path, body: dict[str, object]) -> None:
    if storage.is_remote(path):  # the note is this transaction's own (it created it: `_claim`)
        storage.write_bytes(path, _dumps(body))
        return
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    make_folder(path.parent)
    tmp.write_text(json.dumps(body))
    commit_rename(tmp, path)


def recover(lake: Path, snapshot: Snapshot) -> None:
    """Roll back table commits of a transaction killed before its manifest commit (see the module
    docstring); nothing to do when no pending note is left. Call with the lake's lock held."""
    pending = lake / PENDING_FILE
    if not storage.is_file(pending):
        return
    _roll_back(lake, snapshot, _note_tables(_read_note(pending)))
    storage.remove(pending)


def _note_tables(note: dict[str, object] | None) -> list[str] | None:
    """The tables a note says its writer commits; None when it cannot tell (a damaged note): every
    table then. A note without tables is a claim on S3 that made no table commit yet."""
    if note is None:
        return None
    tables = note.get("tables", [])
    if not isinstance(tables, list):
        return None
    return [str(t) for t in tables]


def _roll_back(lake: Path, snapshot: Snapshot, tables: list[str] | None) -> None:
    """Commit, for each of ``tables`` (None: every table with a log) whose log went past the version
    ``snapshot`` recorded, the files as they were at that version."""
    if tables is None:
        tables = sorted(
            p.name for p in storage.list_folders(lake) if delta.has_log(p) and p.name != MANIFEST_TABLE
        )
    for table in tables:
        root = lake / table
        if not delta.has_log(root):
            continue
        latest = delta.open_table(root)
        recorded = snapshot.table_versions.get(table)
        if recorded is not None and latest.version() <= recorded:
            continue
        then = set(delta.relative_files(delta.open_table(root, recorded))) if recorded is not None else set()
        now = set(delta.relative_files(latest))
        actions: list[AddAction | RemoveAction] = [
            delta.remove_action(root, root / rel, partitioned=True) for rel in sorted(now - then)
        ]
        actions += [delta.add_action(root, root / rel, partitioned=True) for rel in sorted(then - now)]
        if actions:
            delta.commit(
                root,
                actions,
                schema=pa.schema(latest.schema().to_arrow()),
                partitioned=True,
                app_id="pickeval rollback",
                app_version=latest.version() + 1,
                metadata={"pickeval.operation": "rollback", "pickeval.rolled_back_to": recorded},
            )


def _read_note(path: Path) -> dict[str, object] | None:
    """The pending note at ``path``; None when it is gone (or half-readable: taken as gone)."""
    try:
        note = json.loads(storage.read_bytes(path))
    except (OSError, ValueError):
        return None
    return note if isinstance(note, dict) else None


def _read_tagged_note(path: Path) -> tuple[dict[str, object] | None, str] | None:
    """An S3 lake's pending note and its ETag; None when there is none. A note that is no JSON object
    comes as None with its ETag (`_abandoned`: taken over like a killed writer's)."""
    found = storage.read_tagged(path)
    if found is None:
        return None
    data, etag = found
    try:
        note = json.loads(data)
    except ValueError:
        return None, etag
    return (note if isinstance(note, dict) else None), etag


def _claim(lake: Path, app_id: str, *, lease_s: float, wait_s: float) -> _Note:
    """Create an S3 lake's pending note, or take over an abandoned one (see the module docstring)."""
    pending = lake / PENDING_FILE
    deadline = time.monotonic() + wait_s
    delay = 0.05
    while True:
        body = _note_body(app_id, lease_s)
        etag = storage.put_if_absent(pending, _dumps(body))
        if etag is not None:
            return _Note(pending, body, etag, lease_s)
        found = _read_tagged_note(pending)
        if found is None:
            continue  # deleted between our PUT and our read: try again at once
        note, their_etag = found
        if _abandoned(note):
            taken = _take_over(lake, note, their_etag, body, lease_s=lease_s)
            if taken is not None:
                return taken
            continue  # another writer took it over first: its note is the one to wait for now
        if time.monotonic() > deadline:
            holder = note.get("app_id", "unknown") if note is not None else "unknown"
            msg = (
                f"{storage.uri(lake)}: another run ({holder}) has been committing to the lake for over "
                f"{wait_s:.0f} s; run again when it finished"
            )
            raise LakeLockedError(msg)
        time.sleep(delay)
        delay = min(delay * 2, 1.0)


def _take_over(
    lake: Path, note: dict[str, object] | None, etag: str, body: dict[str, object], *, lease_s: float
) -> _Note | None:
    """Replace the abandoned ``note`` (at version ``etag``) by this writer's ``body``, roll back the
    tables it names, and hold the lake; None when another writer replaced it first.

    The new note names those tables until the rollback is committed: a taker killed meanwhile leaves
    them to the next one (a rollback made twice finds nothing left to do)."""
    tables = _note_tables(note)
    token = (note or {}).get("token")
    taking = {**body, "took_over": token if isinstance(token, str) else UNREADABLE_NOTE, "tables": tables}
    pending = lake / PENDING_FILE
    taken = storage.put_if_match(pending, _dumps(taking), etag)
    if taken is None:
        return None
    mine = _Note(pending, taking, taken, lease_s)
    try:
        _roll_back(lake, read_snapshot(lake), tables)
    except BaseException:  # expired at once: the next writer tries again without waiting a lease
        with contextlib.suppress(LakeLockedError):
            mine.rewrite({**taking, "expires": 0})
        raise
    mine.rewrite({k: v for k, v in taking.items() if k != "tables"})
    return mine


def _dumps(body: dict[str, object]) -> bytes:
    return json.dumps(body).encode()


def _release(claim: _Note) -> None:
    """After a transaction on S3: delete its note if it is still this one's. A transaction that
    raised after its first table commit leaves its note (with its tables) expired instead, so that
    the next writer rolls those commits back at once."""
    if claim.etag is None:
        return
    if "tables" in claim.body:
        with contextlib.suppress(LakeLockedError):  # taken over meanwhile: the taker rolls back
            claim.rewrite({**claim.body, "expires": 0})
    else:
        claim.delete()


@contextlib.contextmanager
def transaction(
    lake: Path,
    *,
    app_id: str,
    migrating: bool = False,
    lease_s: float = LEASE_S,
    wait_s: float | None = None,
) -> Iterator[Transaction]:
    """A transaction on the lake's latest snapshot, committed when the block ends without an error
    (nothing is committed when it raises). Hold the lake's lock around it. ``migrating``: the one
    transaction of `pickeval.lake.migrate`, on a format-4 lake.

    On S3 (see the module docstring): ``lease_s``, how long this transaction's pending note holds
    the lake before a writer of another machine may take it over; ``wait_s``, how long to wait for
    another run's note before `LakeLockedError` (default: `WAIT_S`, read at the call)."""
    if storage.is_remote(lake):
        wait_s = WAIT_S if wait_s is None else wait_s
        if not (lease_s > 0 and wait_s >= 0):
            msg = f"lease_s={lease_s}, wait_s={wait_s}: the lease must be over 0 s and the wait 0 s or more"
            raise ConfigError(msg)
        claim = _claim(lake, app_id, lease_s=lease_s, wait_s=wait_s)
        try:
            tx = Transaction(lake, read_snapshot(lake, migrating=migrating), app_id=app_id, note=claim)
            yield tx
            tx.snapshot = tx.commit()
        finally:
            _release(claim)
        return
    if not lake.is_dir():
        msg = (
            f"{lake}: no such lake folder; create it first (`Lake(path, create=True)`, or `pickeval ingest`)"
        )
        raise LakeError(msg)
    base = read_snapshot(lake, migrating=migrating)
    recover(lake, base)
    tx = Transaction(lake, base, app_id=app_id)
    yield tx
    tx.snapshot = tx.commit()
