"""Run the ``pickeval`` command and SIGKILL it (with its workers) at a named step of a write.

    python -m tests.support.kill_at STEP pickeval-args...

The kill is sent by the process that reaches the step, to the whole process group, so it lands at that
step every time, not when a poller happens to look: the test is as deterministic as the code it runs.
`run_killed_at` starts it in a new session, so that the group is this run alone, and returns once
the run and every worker of it are gone. The steps inside a commit (`IN_COMMIT`) can be reached in
the run's ``nth`` transaction instead of its first: the run commits ``nth - 1`` times whole, so the
kill lands on a lake whose snapshot records every table a rollback must go back to.

The steps are those of `pickeval.lake.transaction` on local disk and on S3: each one applies to both
stores unless `S3_ONLY` names it (the pending note's claim and a cut upload have no local
counterpart: the lock is the kernel's, and a local file is renamed into place whole).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow.parquet as pq

from pickeval.lake import delta, durable, parquet, storage, store, transaction
from pickeval.lake.parquet import PartWriter
from pickeval.lake.snapshot import MANIFEST_TABLE

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    import pyarrow as pa

REPO = Path(__file__).resolve().parents[2]
NTH_ENV = "PICKEVAL_TEST_KILL_NTH"
"""The transaction in which a step of `IN_COMMIT` kills (1: the run's first)."""


def _kill() -> None:
    # The run and its workers at once. Unlike a power cut, a kill keeps what the kernel buffered: that
    # the commits survive that too is tested by the fsync order (tests/lake/test_durable.py).
    os.killpg(os.getpgrp(), signal.SIGKILL)
    signal.pause()  # never reached: SIGKILL is delivered to the sender before the call returns


_begun = [0]  # the run's commits that began and change the lake (the driver's; workers commit none)


def _count_commits() -> None:
    original = transaction.Transaction.commit

    def counted(self: transaction.Transaction) -> Any:
        if self.changed_tables() or self.manifest.entries != self.base.manifest.entries:
            _begun[0] += 1  # a transaction that changes nothing commits nothing (features' prune)
        return original(self)

    transaction.Transaction.commit = counted  # type: ignore[method-assign]


def _kill_in_nth() -> None:
    """Kill when the run is in its ``nth`` transaction (`NTH_ENV`); go on in the earlier ones."""
    if _begun[0] == int(os.environ.get(NTH_ENV, "1")):
        _kill()


def _after(owner: Any, name: str, kill: Callable[[], None] = _kill) -> None:
    original: Callable[..., Any] = getattr(owner, name)

    def then_kill(*args: Any, **kwargs: Any) -> Any:
        made = original(*args, **kwargs)
        kill()
        return made

    setattr(owner, name, then_kill)


def _before(owner: Any, name: str) -> None:
    def kill_instead(*_: Any, **__: Any) -> None:
        _kill()

    setattr(owner, name, kill_instead)


def _manifest_commit_killed(root: Path, *args: Any, **kwargs: Any) -> int:
    if root.name == MANIFEST_TABLE:
        _kill_in_nth()  # every table committed and the manifest's new file written, its commit not made
    return commit(root, *args, **kwargs)


commit = delta.commit
upload_rows = parquet._upload  # the S3 branch of write_atomic, replaced below


def _cut(sink: Any) -> None:
    """Kill with ``sink``'s bytes sent but the upload not completed: S3 makes an object of an upload
    only when its stream closes (a multipart upload completes), so nobody ever sees this one."""
    sink.flush()
    _kill()


def _file_rename_killed(table: str, *, after: bool) -> Callable[[Path, Path], None]:
    """A `commit_rename` of `write_atomic` that kills at the first file of ``table``: before its
    rename (the temporary file written and fsynced) or just after it."""

    def rename(tmp: Path, target: Path) -> None:
        if table in target.parts and not after:
            _kill()
        durable.commit_rename(tmp, target)
        if table in target.parts:
            _kill()

    return rename


def _file_upload_killed(table: str, *, after: bool) -> Callable[[pa.Table, Path, Any], None]:
    """The S3 branch of `write_atomic` (an upload, no rename) killed at the first file of ``table``:
    its bytes sent, the upload not completed (`_cut`), or just after the upload completed."""

    def upload(rows: pa.Table, path: Path, layout: Any) -> None:
        if table not in path.parts:
            upload_rows(rows, path, layout)
            return
        if after:
            upload_rows(rows, path, layout)
            _kill()
        sink = storage.open_output(path)
        pq.write_table(rows, sink, row_group_size=layout.row_group_size, **layout.options(rows.column_names))
        _cut(sink)

    return upload


def _first_file_killed(table: str, *, after: bool) -> None:
    """Kill at the first file of ``table`` that a worker writes: on local disk at its rename into
    place, on S3 at its upload (`_file_rename_killed`, `_file_upload_killed`)."""
    setattr(parquet, "commit_rename", _file_rename_killed(table, after=after))  # noqa: B010
    setattr(parquet, "_upload", _file_upload_killed(table, after=after))  # noqa: B010


def _note_written_killed() -> None:
    """Kill once the pending note names the tables about to be committed: written on local disk
    (`_write_note`), rewritten on S3 (the note the transaction claimed, `_Note.rewrite`; not a
    takeover's note nor a release's)."""
    _after(transaction, "_write_note", _kill_in_nth)
    original = transaction._Note.rewrite

    def rewrite(self: transaction._Note, body: dict[str, object]) -> None:
        original(self, body)
        if "tables" in body and "took_over" not in body and body.get("expires") != 0:
            _kill_in_nth()

    transaction._Note.rewrite = rewrite  # type: ignore[method-assign]


def _upload_cut(local: Path, path: Path) -> None:
    """`storage.upload` of an ingest's worker cut short at its first part file (`_cut`)."""
    sink = storage.open_output(path)
    with local.open("rb") as source:
        sink.write(source.read())
    _cut(sink)


STEPS: dict[str, Callable[[], None]] = {
    # a worker has staged a whole source (its part files closed in _staging/); nothing committed yet
    "staged": lambda: _after(PartWriter, "close"),
    # S3: a worker's upload of its first part file is cut (its bytes sent, no object made)
    "upload-cut": lambda: setattr(storage, "upload", _upload_cut),
    # the first source's part files are moved into the lake (S3: uploaded), no table commit is made
    "parts-moved": lambda: _before(transaction.Transaction, "commit"),
    # S3: the first transaction's pending note is claimed (a conditional PUT), its snapshot not read
    "note-claimed": lambda: _after(transaction, "_claim"),
    # the pending note names the tables about to be committed; none is committed
    "note-written": lambda: _note_written_killed(),
    # the first source's first table is committed (its Delta log), the other tables and the manifest not
    "table-committed": lambda: _after(transaction.Transaction, "_commit_table", _kill_in_nth),
    # the first source's tables are all committed, the manifest's commit is not made
    "manifest-committing": lambda: setattr(delta, "commit", _manifest_commit_killed),
    # the manifest's commit is made (the commit point), the pending note is not deleted
    "manifest-committed": lambda: _after(transaction.Transaction, "_commit_manifest", _kill_in_nth),
    # the first source is committed (the manifest's commit made), the others are not
    "first-commit": lambda: _after(transaction.Transaction, "commit"),
    # pickeval features: the first batch's files committed by the driver, the next batches' not
    "first-batch-committed": lambda: _after(store.Lake, "commit_files"),
    # pickeval features: the first batch's features file written, not renamed into place (S3: its
    # upload cut)
    "features-renaming": lambda: _first_file_killed("features", after=False),
    # pickeval features: the first batch's features file in place (S3: uploaded), its crops not written
    "first-features-file": lambda: _first_file_killed("features", after=True),
    # pickeval features --candidates: the first batch's candidate features file written, not renamed
    "candidate-features-renaming": lambda: _first_file_killed("candidate_features", after=False),
    # pickeval features --candidates: the first batch's candidate features file in place, no other
    "first-candidate-features-file": lambda: _first_file_killed("candidate_features", after=True),
}
"""Where the run is killed: an ingest's steps in the order it reaches them, then a feature run's."""

IN_COMMIT = ("note-written", "table-committed", "manifest-committing", "manifest-committed")
"""The steps inside one transaction's commit, which `NTH_ENV` can move to a later transaction."""
S3_ONLY = ("upload-cut", "note-claimed")
"""Steps of a lake on S3 alone (see the module docstring)."""


def run_killed_at(step: str, args: Sequence[str], *, nth: int = 1) -> None:
    """Run ``pickeval ARGS`` until it kills itself and its workers at ``step`` (of its ``nth``
    transaction, for a step of `IN_COMMIT`); wait until all of them are gone, so that what runs
    next cannot race a dying worker's writes."""
    assert nth == 1 or step in IN_COMMIT, f"{step}: only the steps inside a commit take nth"
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
        NTH_ENV: str(nth),
    }
    command = [sys.executable, "-m", "tests.support.kill_at", step, *args]
    process = subprocess.Popen(
        command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True, cwd=REPO, env=env
    )
    _, stderr = process.communicate(timeout=300)
    assert process.returncode == -signal.SIGKILL, f"not killed at {step}: {stderr.decode()}"
    deadline = time.monotonic() + 60
    while True:
        try:
            os.killpg(process.pid, 0)
        except ProcessLookupError:
            return
        assert time.monotonic() < deadline, "a killed run's worker is still alive after 60 s"
        time.sleep(0.01)


def main(argv: list[str]) -> None:
    step, *args = argv
    _count_commits()
    STEPS[step]()
    from pickeval.cli import app  # after the patches: nothing holds the unpatched names

    app(args, prog_name="pickeval")


if __name__ == "__main__":
    main(sys.argv[1:])
