"""The leaderboard marks a checkpoint best only when it is significantly better than the baseline
(DeLong's paired test, Holm-corrected over the checkpoints), else says none is distinguishable."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import pytest

from pickeval.reports.leaderboard import best_checkpoint

from ._synthetic import BETTER, SAME, WORSE, synthetic_run

if TYPE_CHECKING:
    from pickeval.reports import RunRows


@pytest.fixture(scope="module")
def rows() -> RunRows:
    return synthetic_run(n_replicates=20)[0]


def _entry(rows: RunRows, mid: str) -> tuple[dict[str, Any], RunRows, Any]:
    record = {"model_id": mid, "created": datetime(2026, 3, 2, tzinfo=UTC), "path": mid}
    return record, rows, rows.get(mid, "auc", method="scene_bootstrap")


def test_the_best_is_significantly_better_not_merely_highest(rows: RunRows) -> None:
    entries = [_entry(rows, m) for m in (SAME, BETTER, WORSE)]
    best, line = best_checkpoint(entries)
    assert (
        best == 1 and line.startswith("1 of 3 checkpoints significantly better") and "Holm-corrected" in line
    )


def test_a_highest_auc_that_is_not_significant_is_not_starred(rows: RunRows) -> None:
    # the twin's AUC is above the baseline's or below it by chance: never "best"
    best, line = best_checkpoint([_entry(rows, SAME), _entry(rows, WORSE)])
    assert best is None
    assert line.startswith("No checkpoint is distinguishable from the baseline as better")
    assert line.endswith("1 significantly worse")
    assert best_checkpoint([]) == (None, "")
