"""The ``checkpoints`` table: every attempt to evaluate a checkpoint, appended; the newest row of a
checkpoint is its state (``evaluated`` with its run and the test set it was evaluated on, or
``failed`` with its error)."""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pickeval.lake.results import write_partitioned
from pickeval.reports.leaderboard import newest_records
from pickeval.schemas.results import ALL_CELLS, CHECKPOINTS

if TYPE_CHECKING:
    from collections.abc import Sequence
    from datetime import datetime

    from pickeval.lake import Lake

__all__ = [
    "DEFERRED",
    "EVALUATED",
    "FAILED",
    "SKIPPED",
    "WAITING",
    "CheckpointRecord",
    "pick_set_digest",
    "read_registry",
    "record",
]

EVALUATED = "evaluated"
FAILED = "failed"
# Statuses of a pass's outcome that are never stored: a folder that is not a scorable model, a
# checkpoint a lake-side problem kept from being evaluated, and a folder still being written (all
# three are looked at again next pass).
SKIPPED = "skipped"
DEFERRED = "deferred"
WAITING = "waiting"


def pick_set_digest(pick_ids: Sequence[str]) -> str:
    """The fingerprint of a test set: a sha256 prefix over its sorted pick ids (order-free)."""
    return hashlib.sha256("\n".join(sorted(pick_ids)).encode()).hexdigest()[:16]


@dataclass(frozen=True)
class CheckpointRecord:
    checkpoint_id: str
    path: str
    created: datetime
    recorded_at: datetime
    status: str  # EVALUATED or FAILED (SKIPPED, DEFERRED, WAITING: outcomes of a pass, never stored)
    model_id: str = ""
    kind: str = ""
    name: str = ""
    error: str = ""
    run_id: str = ""
    split: str = ""
    test_set: str = ""  # `pick_set_digest` of the test picks it was evaluated on ('' when not evaluated)
    test_picks: int = 0

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["created"] = self.created.isoformat()
        data["recorded_at"] = self.recorded_at.isoformat()
        return data


def read_registry(lake: Lake) -> dict[str, CheckpointRecord]:
    """The newest record of every checkpoint, by checkpoint id."""
    newest: dict[str, CheckpointRecord] = {}
    for row in newest_records(lake):
        values: dict[str, Any] = {k: ("" if v is None else v) for k, v in row.items() if k not in _PARTITIONS}
        values["test_picks"] = int(row["test_picks"] or 0)
        newest[row["checkpoint_id"]] = CheckpointRecord(**values)
    return newest


_PARTITIONS = ("cell_id", "date")


def record(lake: Lake, records: list[CheckpointRecord]) -> None:
    """Append ``records`` (the caller holds the lake's lock)."""
    if not records:
        return
    rows = [{**asdict(r), "cell_id": ALL_CELLS, "date": r.recorded_at.date().isoformat()} for r in records]
    table = pa.Table.from_pylist(rows, schema=CHECKPOINTS)
    stamp = max(r.recorded_at for r in records).strftime("%Y%m%dT%H%M%S%f")
    write_partitioned(lake, "checkpoints", table, prefix=f"ckpt-{stamp}", key="checkpoint_id")
