"""What one pass did and where the registry stands: a line per checkpoint, a summary, one JSON object."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pickeval.errors import EXIT_FAILED, EXIT_OK
from pickeval.reeval.registry import DEFERRED, FAILED, SKIPPED, WAITING, CheckpointRecord
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.reeval.standings import Standing

__all__ = ["CheckpointOutcome", "ReevalResult"]


@dataclass(frozen=True)
class CheckpointOutcome:
    """One checkpoint as this pass found it. ``paths``: every folder holding it now (a copy is the same
    checkpoint: one outcome with two paths); ``new``: evaluated, failed, deferred or left waiting by
    this pass; ``note``: why an evaluated checkpoint was evaluated again."""

    record: CheckpointRecord
    new: bool
    auc: float | None = None
    baseline_auc: float | None = None
    paths: tuple[str, ...] = ()
    note: str = ""

    @property
    def status(self) -> str:
        return self.record.status

    @property
    def where(self) -> tuple[str, ...]:
        return self.paths or (self.record.path,)

    def line(self) -> str:
        r = self.record
        at = ", ".join(self.where)
        if r.status == SKIPPED:
            return f"skipped     {at}: {r.error}"
        name = f"{r.name or '?'} {r.checkpoint_id[:12]} ({at})"
        versus = f" vs baseline {self.baseline_auc:.3f}" if self.baseline_auc is not None else ""
        auc = f"AUC {self.auc:.3f}{versus}" if self.auc is not None else ""
        if r.status == DEFERRED:
            return f"deferred    {name}: {r.error}"
        if r.status == WAITING:
            return f"waiting     {name}: {r.error}"
        if not self.new:
            since = f"{r.status} on {r.recorded_at:%Y-%m-%d %H:%M}"
            return f"up to date  {name}: {since}" + (f", {auc}" if auc else "")
        if r.status == FAILED:
            return f"failed      {name}: {r.error}"
        again = f" ({self.note})" if self.note else ""
        return f"evaluated   {name}: {auc or 'no AUC stored'}, run {r.run_id}{again}"


@dataclass(frozen=True)
class ReevalResult(Tabular):
    """One pass: its outcomes (in path order), the leaderboard files (rebuilt by this pass when
    ``rebuilt``, else as an earlier pass left them) and the registry's standings after it."""

    lake: Path
    split: str
    outcomes: tuple[CheckpointOutcome, ...]
    leaderboard: tuple[Path, ...] = ()
    warnings: tuple[str, ...] = field(default=())
    standings: tuple[Standing, ...] = ()
    rebuilt: bool = False

    def to_arrow(self) -> pa.Table:
        """One row per checkpoint found: its registry record, its paths, whether this pass evaluated
        it, its AUC."""
        return pa.Table.from_pylist(
            [
                {
                    **asdict(o.record),
                    "paths": list(o.where),
                    "new": o.new,
                    "auc": o.auc,
                    "baseline_auc": o.baseline_auc,
                }
                for o in self.outcomes
            ]
        )

    @property
    def new(self) -> list[CheckpointOutcome]:
        return [o for o in self.outcomes if o.new]

    @property
    def failed(self) -> list[CheckpointOutcome]:
        return [o for o in self.new if o.status == FAILED]

    @property
    def deferred(self) -> list[CheckpointOutcome]:
        return [o for o in self.new if o.status == DEFERRED]

    @property
    def waiting(self) -> list[CheckpointOutcome]:
        return [o for o in self.new if o.status == WAITING]

    @property
    def skipped(self) -> list[CheckpointOutcome]:
        return [o for o in self.outcomes if o.status == SKIPPED]

    @property
    def exit_code(self) -> int:
        """0: every new checkpoint evaluated (or nothing new, or still being written); 1: some failed,
        or a lake-side problem deferred some to the next pass."""
        return EXIT_FAILED if self.failed or self.deferred else EXIT_OK

    def summary(self) -> str:
        known = [o for o in self.outcomes if not o.new and o.status != SKIPPED]
        skipped = f", {len(self.skipped)} skipped (not scorable)" if self.skipped else ""
        if not self.new:
            return f"nothing new: {len(known)} checkpoints already in the registry{skipped}; nothing written"
        done = len(self.new) - len(self.failed) - len(self.deferred) - len(self.waiting)
        deferred = f", {len(self.deferred)} deferred to the next pass (lake-side)" if self.deferred else ""
        waiting = f", {len(self.waiting)} still being written (judged next pass)" if self.waiting else ""
        failed = f"{len(self.failed)} failed{deferred}{waiting}"
        return f"{done} evaluated, {failed}, {len(known)} up to date{skipped}"

    def lines(self) -> list[str]:
        lines = [o.line() for o in self.outcomes]
        lines.append(self.summary())
        lines += [f"leaderboard: {p}" for p in self.leaderboard]
        lines += [f"warning: {w}" for w in self.warnings]
        return lines

    def to_json(self) -> dict[str, Any]:
        return {
            "lake": str(self.lake),
            "split": self.split,
            "nothing_new": not self.new,
            "exit_code": self.exit_code,
            "summary": self.summary(),
            "checkpoints": [
                {
                    **o.record.to_json(),
                    "paths": list(o.where),
                    "new": o.new,
                    "auc": o.auc,
                    "baseline_auc": o.baseline_auc,
                    "note": o.note,
                }
                for o in self.outcomes
            ],
            "standings": [s.to_json() for s in self.standings],
            "leaderboard": [str(p) for p in self.leaderboard],
            "leaderboard_rebuilt": self.rebuilt,
            "warnings": list(self.warnings),
        }
