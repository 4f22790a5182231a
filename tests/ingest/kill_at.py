"""Run the ``pickeval`` command and SIGKILL it (with its workers) at a named step of an ingest.

    python -m tests.ingest.kill_at STEP pickeval-args...

The kill is sent by the process that reaches the step, to the whole process group, so it lands at that
step every time, not when a poller happens to look: the test is as deterministic as the code it runs.
Start it in a new session (``start_new_session=True``) so that the group is this run alone.
"""

from __future__ import annotations

import os
import signal
import sys
from typing import TYPE_CHECKING, Any

from pickeval.ingest import commit
from pickeval.lake import durable, manifest
from pickeval.lake.layout import MANIFEST_FILE
from pickeval.lake.parquet import PartWriter

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path


def _kill() -> None:
    os.killpg(os.getpgrp(), signal.SIGKILL)  # the run and its workers, at once, as a power cut would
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


def _manifest_rename_killed(tmp: Path, target: Path) -> None:
    if target.name == MANIFEST_FILE:
        _kill()  # the new manifest is written and fsynced under its temporary name, not renamed
    durable.commit_rename(tmp, target)


STEPS: dict[str, Callable[[], None]] = {
    # a worker has staged a whole source (its part files closed in _staging/); nothing committed yet
    "staged": lambda: _after(PartWriter, "close"),
    # the first source's part files are moved into the lake, its manifest row is not written
    "parts-moved": lambda: _before(commit.LakeCommitter, "_record"),
    # the manifest with the first source is on disk under its temporary name, the rename is not done
    "manifest-renaming": lambda: setattr(manifest, "commit_rename", _manifest_rename_killed),
    # the first source is committed (its manifest renamed into place), the others are not
    "first-commit": lambda: _after(manifest.Manifest, "save"),
}
"""Where the run is killed, in the order an ingest reaches them."""


def main(argv: list[str]) -> None:
    step, *args = argv
    STEPS[step]()
    from pickeval.cli import app  # after the patches: nothing holds the unpatched names

    app(args, prog_name="pickeval")


if __name__ == "__main__":
    main(sys.argv[1:])
