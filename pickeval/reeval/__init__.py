"""The checkpoint registry and scheduled re-evaluation (`pickeval reeval`).

>>> result = reevaluate("lake", "checkpoints/")   # once, from cron or a systemd timer
>>> result.exit_code                              # 0 all done, 1 some checkpoint failed

Every checkpoint folder (``pickeval-model.json``) under a tree is identified by the content of its
files, recorded in the lake's ``checkpoints`` table, and, once, scored on the frozen test picks of
a split and evaluated against the baseline; ``leaderboard.html`` and ``.md`` are rebuilt after
every pass that found something new. Above the report layer: it renders the leaderboard.
"""

from __future__ import annotations

from pickeval.reeval.discover import FoundCheckpoint, find_checkpoints, folder_digest
from pickeval.reeval.job import REEVAL_LOCK, CheckpointOutcome, ReevalResult, reevaluate, watch
from pickeval.reeval.registry import EVALUATED, FAILED, CheckpointRecord, read_registry
from pickeval.reeval.scoring import check_scores

__all__ = [
    "EVALUATED",
    "FAILED",
    "REEVAL_LOCK",
    "CheckpointOutcome",
    "CheckpointRecord",
    "FoundCheckpoint",
    "ReevalResult",
    "check_scores",
    "find_checkpoints",
    "folder_digest",
    "read_registry",
    "reevaluate",
    "watch",
]
