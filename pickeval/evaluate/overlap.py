"""The one overlap rule of every evaluation path (`evaluate`, `report`, `reeval`): a model is not
evaluated on picks it learned from.

A model scored on the picks it was fitted on (or early-stopped on) looks better than it is: two lakes
simulated with the same seed share pick ids, and a model trained on one and evaluated on the other
scored above the cell's own ceiling. Each checkpoint records its training picks
(`pickeval.models.training_picks`); the evaluation compares them with the picks it scores and refuses
(`TrainTestOverlapError`, exit code 2) when any is among them, unless the caller allows the overlap:
then the run carries the overlap (its summary's first line, its JSON, its stored rows, the report's
headline). A checkpoint that recorded no training picks is evaluated with a loud warning.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.models.contract import ModelInfo
    from pickeval.models.training_picks import TrainingPicks

__all__ = ["OVERLAP_WARNING", "Overlap", "TrainTestOverlapError", "check_overlap", "overlap_warnings"]

ALLOW_FLAG = "--allow-overlap"
DEFAULT_FIX = f"evaluate on a split it was not trained on, or pass {ALLOW_FLAG}"
OVERLAP_WARNING = "OVERLAP:"
"""How the warning of an allowed overlap starts (a summary puts it first)."""


class TrainTestOverlapError(ConfigError):
    """Some evaluated picks are among a model's training picks (exit code 2: choose another split)."""

    def __init__(self, message: str, overlaps: Sequence[Overlap]) -> None:
        super().__init__(message)
        self.overlaps = tuple(overlaps)


@dataclass(frozen=True)
class Overlap:
    """How many of the evaluated picks a model learned from (``known`` False: it recorded none)."""

    model_id: str
    name: str
    role: str  # the evaluated role (test, validation, ...)
    n_evaluated: int
    n_fitted: int = 0  # evaluated picks among those it was fitted on
    n_early_stopping: int = 0  # ... among those it was early-stopped on
    known: bool = True

    @property
    def n_seen(self) -> int:
        return self.n_fitted + self.n_early_stopping

    def sentence(self) -> str:
        """``model X saw N of the M test picks in training (K fitted, L early-stopping)``."""
        return (
            f"model {self.name} ({self.model_id[:12]}) saw {self.n_seen} of the {self.n_evaluated} "
            f"{self.role} picks in training ({self.n_fitted} fitted, {self.n_early_stopping} early-stopping)"
        )

    def to_json(self) -> dict[str, object]:
        return {
            "model_id": self.model_id,
            "name": self.name,
            "role": self.role,
            "n_evaluated": self.n_evaluated,
            "training_picks_known": self.known,
            "n_seen": self.n_seen if self.known else None,
            "n_fitted": self.n_fitted if self.known else None,
            "n_early_stopping": self.n_early_stopping if self.known else None,
        }


def check_overlap(
    models: Sequence[tuple[ModelInfo, TrainingPicks]],
    picks: Sequence[str],
    *,
    role: str,
    allow_overlap: bool,
) -> tuple[Overlap, ...]:
    """The overlap of each model's training picks with the evaluated ``picks`` (a model named twice,
    e.g. a target that is also the reward model, once); `TrainTestOverlapError` (one line) when any
    model saw one of them and ``allow_overlap`` is False."""
    evaluated = frozenset(picks)
    found = []
    named: set[str] = set()
    for info, training in models:
        if info.model_id in named:
            continue
        named.add(info.model_id)
        if not training.known:
            found.append(Overlap(info.model_id, info.name, role, len(evaluated), known=False))
            continue
        found.append(
            Overlap(
                info.model_id,
                info.name,
                role,
                len(evaluated),
                n_fitted=len(training.train & evaluated),
                n_early_stopping=len(training.validation & evaluated),
            )
        )
    seen = [o for o in found if o.n_seen]
    if seen and not allow_overlap:
        raise TrainTestOverlapError("; ".join(o.sentence() for o in seen) + f"; {DEFAULT_FIX}", seen)
    return tuple(found)


def overlap_warnings(overlaps: Sequence[Overlap]) -> list[str]:
    """The warnings a run carries: each allowed overlap (first), then each model of unknown
    training picks."""
    allowed = [
        f"{OVERLAP_WARNING} {o.sentence()}; its numbers are optimistic (evaluated with {ALLOW_FLAG})"
        for o in overlaps
        if o.n_seen
    ]
    unknown = [
        f"{o.name} ({o.model_id[:12]}) records no training picks (a checkpoint written before pickeval "
        "recorded them): whether it saw the evaluated picks is UNKNOWN; retrain it to record them"
        for o in overlaps
        if not o.known
    ]
    return allowed + unknown
