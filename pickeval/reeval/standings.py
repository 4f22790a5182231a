"""The current standings of the registry: every registered checkpoint with its stored AUC, interval,
baseline and status, read from the ``checkpoints`` and ``evaluations`` tables (never recomputed).

What `pickeval reeval --json` gives on every pass, a pass with nothing new included: a scheduler's
task sees the whole board, not only what this pass did.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pickeval.reports.leaderboard import best_checkpoint, current_test_set, listed_records
from pickeval.reports.stored import read_runs

if TYPE_CHECKING:
    from datetime import datetime

    from pickeval.lake import Lake

__all__ = ["Standing", "read_standings"]

_AUC = "scene_bootstrap"


@dataclass(frozen=True)
class Standing:
    checkpoint_id: str
    model_id: str
    name: str
    kind: str
    path: str
    status: str
    created: datetime
    recorded_at: datetime
    run_id: str = ""
    split: str = ""
    error: str = ""
    auc: float | None = None
    auc_low: float | None = None
    auc_high: float | None = None
    baseline_auc: float | None = None
    auc_difference: float | None = None
    delong_p: float | None = None
    test_picks: int | None = None
    test_set: str = ""  # the test set it was evaluated on (`pick_set_digest`)
    comparable: bool = False  # evaluated on the current test set: compared, and may be best
    best: bool = False

    def to_json(self) -> dict[str, Any]:
        return {
            "checkpoint_id": self.checkpoint_id,
            "model_id": self.model_id,
            "name": self.name,
            "kind": self.kind,
            "path": self.path,
            "status": self.status,
            "created": self.created.isoformat(),
            "recorded_at": self.recorded_at.isoformat(),
            "run_id": self.run_id,
            "split": self.split,
            "error": self.error,
            "auc": self.auc,
            "auc_interval": None if self.auc_low is None else [self.auc_low, self.auc_high],
            "baseline_auc": self.baseline_auc,
            "auc_difference": self.auc_difference,
            "delong_p": self.delong_p,
            "test_picks": self.test_picks,
            "test_set": self.test_set,
            "comparable": self.comparable,
            "best": self.best,
        }


def read_standings(lake: Lake, *, test_set: str | None = None) -> list[Standing]:
    """Every registered checkpoint, newest first, as the leaderboard lists them; ``best`` marks the one
    the leaderboard stars (significantly better than the baseline after Holm's correction, the highest
    AUC of those, among the checkpoints evaluated on ``test_set``: by default the test set of the
    newest evaluation), and none when no checkpoint is."""
    records = listed_records(lake)
    test_set = test_set if test_set is not None else current_test_set(records)
    runs = read_runs(lake, {r["run_id"] for r in records if r["status"] == "evaluated" and r["run_id"]})
    standings = []
    entries = []
    for r in records:
        numbers: dict[str, Any] = {}
        run = runs.get(r["run_id"] or "")
        auc = run.get(r["model_id"], "auc", method=_AUC) if run is not None else None
        entries.append((r, run, auc))
        if run is not None and auc is not None:
            diff = run.get(r["model_id"], "auc_difference", method="scene_bootstrap_paired")
            numbers = {
                "auc": auc.value,
                "auc_low": auc.low,
                "auc_high": auc.high,
                "baseline_auc": run.value(run.baseline_id, "auc", method=_AUC),
                "auc_difference": diff.value if diff is not None else None,
                "delong_p": run.value(r["model_id"], "delong_p", method="delong_paired"),
                "test_picks": auc.n,
                "test_set": r["test_set"] or "",
                "comparable": test_set is None or r["test_set"] == test_set,
            }
        standings.append(
            Standing(
                checkpoint_id=r["checkpoint_id"],
                model_id=r["model_id"] or "",
                name=r["name"] or "",
                kind=r["kind"] or "",
                path=r["path"] or "",
                status=r["status"],
                created=r["created"],
                recorded_at=r["recorded_at"],
                run_id=r["run_id"] or "",
                split=r["split"] or "",
                error=r["error"] or "",
                **numbers,
            )
        )
    best, _ = best_checkpoint(entries, test_set=test_set)
    if best is not None:
        standings[best] = Standing(**{**standings[best].__dict__, "best": True})
    return standings
