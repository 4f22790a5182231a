"""Holding a lake's writer lock in another process, as a concurrent run would."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

HOLDER = "a test holding the lock"


@contextlib.contextmanager
def lock_held_elsewhere(lake: Path) -> Iterator[subprocess.Popen[bytes]]:
    """A child process holds ``lake``'s lock (as ``HOLDER``) for the body of the ``with``."""
    script = (
        "import sys, time; from pickeval.lake import Lake\n"
        f"with Lake(sys.argv[1]).lock({HOLDER!r}):\n"
        "    print('held', flush=True); time.sleep(120)\n"
    )
    holder = subprocess.Popen([sys.executable, "-c", script, str(lake)], stdout=subprocess.PIPE)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == b"held\n"
        yield holder
    finally:
        holder.kill()
        holder.wait()
