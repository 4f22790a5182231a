"""The checkpoint registry and scheduled re-evaluation (`pickeval reeval`).

>>> result = reevaluate("lake", "checkpoints/")   # once, from cron or a systemd timer
>>> result.exit_code                              # 0 all done, 1 some checkpoint failed or deferred

Every checkpoint folder (``pickeval-model.json``) under a tree is identified by the content of its
files, recorded in the lake's ``checkpoints`` table, and, once, scored on the frozen test picks of
a split and evaluated against the baseline; ``leaderboard.html`` and ``.md`` are rebuilt after
every pass that recorded something. Pretraining folders are skipped as not scorable; a lake-side
problem defers a checkpoint to the next pass instead of failing it. Above the report layer: it
renders the leaderboard.
"""

from __future__ import annotations

from pickeval.reeval.discover import NOT_SCORABLE, FoundCheckpoint, find_checkpoints, folder_digest
from pickeval.reeval.interrupts import PassInterrupted
from pickeval.reeval.job import REEVAL_LOCK, reevaluate
from pickeval.reeval.outcome import CheckpointOutcome, ReevalResult
from pickeval.reeval.registry import (
    DEFERRED,
    EVALUATED,
    FAILED,
    SKIPPED,
    WAITING,
    CheckpointRecord,
    pick_set_digest,
    read_registry,
)
from pickeval.reeval.scoring import check_scores
from pickeval.reeval.standings import Standing, read_standings
from pickeval.reeval.watching import WatchLog, watch

__all__ = [
    "DEFERRED",
    "EVALUATED",
    "FAILED",
    "NOT_SCORABLE",
    "REEVAL_LOCK",
    "SKIPPED",
    "WAITING",
    "CheckpointOutcome",
    "CheckpointRecord",
    "FoundCheckpoint",
    "PassInterrupted",
    "ReevalResult",
    "Standing",
    "WatchLog",
    "check_scores",
    "find_checkpoints",
    "folder_digest",
    "pick_set_digest",
    "read_registry",
    "read_standings",
    "reevaluate",
    "watch",
]
