"""The lake's lock: one writer at a time (ingest, features, repair, predict), readers never wait.

A POSIX record lock (``lockf``) on ``<lake>/.pickeval.lock``. It belongs to the process that took it:
forked workers do not inherit it, and the kernel releases it when that process dies, so a killed run
never leaves a stale lock behind. The file records who holds the lock, for the error of the next run.

A lake on S3 has no such lock: runs on many machines write their files side by side, and each
transaction takes the lake for its commits alone, through its pending note's conditional PUT
(`pickeval.lake.transaction`).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from typing import TYPE_CHECKING

from pickeval.errors import LakeError, LakeLockedError
from pickeval.lake import storage
from pickeval.lake.layout import LOCK_FILE

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path


@contextlib.contextmanager
def lake_lock(lake: Path, purpose: str, *, name: str = LOCK_FILE) -> Iterator[None]:
    """Hold the lake's lock for ``purpose`` (e.g. ``"pickeval ingest"``); `LakeLockedError` if held.

    ``name`` picks another lock file for a job that must not overlap itself while it takes the
    writer lock in its steps (a re-evaluation predicting and evaluating): POSIX locks of one process
    on one file do not nest, so such a job holds a lock of its own."""
    if storage.is_remote(lake):  # transactions take the lake one at a time (see the module docstring)
        yield
        return
    try:
        handle = (lake / name).open("a+")
    except OSError as err:
        msg = f"{lake}: cannot open the lake's lock file ({err.strerror or err}); is it a writable folder?"
        raise LakeError(msg) from err
    with handle:
        try:
            fcntl.lockf(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            handle.seek(0)
            holder = handle.read().strip() or "another run"
            msg = f"{lake}: the lake is locked by {holder}; wait for it to finish, then run again"
            raise LakeLockedError(msg) from err
        handle.seek(0)
        handle.truncate()
        handle.write(f"{purpose} (pid {os.getpid()})\n")
        handle.flush()
        try:
            yield
        finally:
            handle.seek(0)
            handle.truncate()
