"""The ``checkpoints`` table: every attempt to evaluate a checkpoint, appended; the newest row of a
checkpoint is its state (``evaluated`` with its run, or ``failed`` with its error)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pickeval.lake.results import read_result, write_partitioned
from pickeval.schemas.results import ALL_CELLS, CHECKPOINTS

if TYPE_CHECKING:
    from datetime import datetime

    from pickeval.lake import Lake

__all__ = ["DEFERRED", "EVALUATED", "FAILED", "SKIPPED", "CheckpointRecord", "read_registry", "record"]

EVALUATED = "evaluated"
FAILED = "failed"
# Statuses of a pass's outcome that are never stored: a folder that is not a scorable model, and a
# checkpoint a lake-side problem kept from being evaluated (it is tried again next pass).
SKIPPED = "skipped"
DEFERRED = "deferred"


@dataclass(frozen=True)
class CheckpointRecord:
    checkpoint_id: str
    path: str
    created: datetime
    recorded_at: datetime
    status: str  # EVALUATED or FAILED (SKIPPED, DEFERRED: outcomes of a pass, never stored)
    model_id: str = ""
    kind: str = ""
    name: str = ""
    error: str = ""
    run_id: str = ""
    split: str = ""

    def to_json(self) -> dict[str, Any]:
        data = asdict(self)
        data["created"] = self.created.isoformat()
        data["recorded_at"] = self.recorded_at.isoformat()
        return data


def read_registry(lake: Lake) -> dict[str, CheckpointRecord]:
    """The newest record of every checkpoint, by checkpoint id."""
    rows = read_result(lake, "checkpoints").drop_columns(["cell_id", "date"]).to_pylist()
    newest: dict[str, CheckpointRecord] = {}
    for row in sorted(rows, key=lambda r: r["recorded_at"]):
        values: dict[str, Any] = {k: ("" if v is None else v) for k, v in row.items()}
        record = CheckpointRecord(**values)
        newest[record.checkpoint_id] = record
    return newest


def record(lake: Lake, records: list[CheckpointRecord]) -> None:
    """Append ``records`` (the caller holds the lake's lock)."""
    if not records:
        return
    rows = [{**asdict(r), "cell_id": ALL_CELLS, "date": r.recorded_at.date().isoformat()} for r in records]
    table = pa.Table.from_pylist(rows, schema=CHECKPOINTS)
    stamp = max(r.recorded_at for r in records).strftime("%Y%m%dT%H%M%S%f")
    write_partitioned(lake, "checkpoints", table, prefix=f"ckpt-{stamp}", key="checkpoint_id")
