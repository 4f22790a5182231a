"""A record of a lake commit's durable steps, in order: each fsync (by the path of its descriptor)
and each Delta commit (by its table's URI), for the tests that check their order."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from deltalake import DeltaTable

if TYPE_CHECKING:
    import pytest


def record_commit_events(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """From now on, ``fsync PATH`` and ``commit TABLE_URI`` appended as they happen (and still done)."""
    events: list[str] = []
    fsync = os.fsync
    original = DeltaTable.create_write_transaction

    def spy_fsync(fd: int) -> None:
        events.append(f"fsync {Path(f'/proc/self/fd/{fd}').readlink()}")
        fsync(fd)

    def spy_commit(self: DeltaTable, *args: Any, **kwargs: Any) -> None:
        events.append(f"commit {self.table_uri}")
        original(self, *args, **kwargs)

    monkeypatch.setattr(os, "fsync", spy_fsync)
    monkeypatch.setattr(DeltaTable, "create_write_transaction", spy_commit)
    return events
