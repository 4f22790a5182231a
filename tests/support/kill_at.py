"""Run the ``pickeval`` command and SIGKILL it (with its workers) at a named step of a write.

    python -m tests.support.kill_at STEP pickeval-args...

The kill is sent by the process that reaches the step, to the whole process group, so it lands at that
step every time, not when a poller happens to look: the test is as deterministic as the code it runs.
`run_killed_at` starts it in a new session, so that the group is this run alone, and returns once
the run and every worker of it are gone.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pickeval.lake import delta, durable, parquet, store, transaction
from pickeval.lake.parquet import PartWriter
from pickeval.lake.snapshot import MANIFEST_TABLE

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

REPO = Path(__file__).resolve().parents[2]


def _kill() -> None:
    # The run and its workers at once. Unlike a power cut, a kill keeps what the kernel buffered: that
    # the commits survive that too is tested by the fsync order (tests/lake/test_durable.py).
    os.killpg(os.getpgrp(), signal.SIGKILL)
    signal.pause()  # never reached: SIGKILL is delivered to the sender before the call returns


def _after(owner: Any, name: str) -> None:
    original: Callable[..., Any] = getattr(owner, name)

    def then_kill(*args: Any, **kwargs: Any) -> Any:
        original(*args, **kwargs)
        _kill()

    setattr(owner, name, then_kill)


def _before(owner: Any, name: str) -> None:
    def kill_instead(*_: Any, **__: Any) -> None:
        _kill()

    setattr(owner, name, kill_instead)


def _manifest_commit_killed(root: Path, *args: Any, **kwargs: Any) -> int:
    if root.name == MANIFEST_TABLE:
        _kill()  # every table committed and the manifest's new file written, its Delta commit not made
    return commit(root, *args, **kwargs)


commit = delta.commit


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


STEPS: dict[str, Callable[[], None]] = {
    # a worker has staged a whole source (its part files closed in _staging/); nothing committed yet
    "staged": lambda: _after(PartWriter, "close"),
    # the first source's part files are moved into the lake, no table commit is made
    "parts-moved": lambda: _before(transaction.Transaction, "commit"),
    # the first source's first table is committed (its Delta log), the other tables and the manifest not
    "table-committed": lambda: _after(transaction.Transaction, "_commit_table"),
    # the first source's tables are all committed, the manifest's commit is not made
    "manifest-committing": lambda: setattr(delta, "commit", _manifest_commit_killed),
    # the first source is committed (the manifest's commit made), the others are not
    "first-commit": lambda: _after(transaction.Transaction, "commit"),
    # pickeval features: the first batch's files committed by the driver, the next batches' not
    "first-batch-committed": lambda: _after(store.Lake, "commit_files"),
    # pickeval features: the first batch's features file written, not renamed into place
    "features-renaming": lambda: setattr(
        parquet, "commit_rename", _file_rename_killed("features", after=False)
    ),
    # pickeval features: the first batch's features file in place, its crops not written
    "first-features-file": lambda: setattr(
        parquet, "commit_rename", _file_rename_killed("features", after=True)
    ),
    # pickeval features --candidates: the first batch's candidate features file written, not renamed
    "candidate-features-renaming": lambda: setattr(
        parquet, "commit_rename", _file_rename_killed("candidate_features", after=False)
    ),
    # pickeval features --candidates: the first batch's candidate features file in place, no other
    "first-candidate-features-file": lambda: setattr(
        parquet, "commit_rename", _file_rename_killed("candidate_features", after=True)
    ),
}
"""Where the run is killed: an ingest's steps in the order it reaches them, then a feature run's."""


def run_killed_at(step: str, args: Sequence[str]) -> None:
    """Run ``pickeval ARGS`` until it kills itself and its workers at ``step``; wait until all of them
    are gone, so that what runs next cannot race a dying worker's writes."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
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
    STEPS[step]()
    from pickeval.cli import app  # after the patches: nothing holds the unpatched names

    app(args, prog_name="pickeval")


if __name__ == "__main__":
    main(sys.argv[1:])
