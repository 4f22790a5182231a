"""The stored scores of a run's picks, for the figures that need one number per pick (score
histograms per outcome, calibration in quantile bins): read from the ``predictions`` table for the
picks of the run's split and role, never recomputed by a model."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.models.contract import labels_of
from pickeval.models.predict import scores_of
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.lake import Lake
    from pickeval.reports.stored import RunRows

__all__ = ["RunScores", "read_run_scores"]


@dataclass(frozen=True)
class RunScores:
    """Labels (True = success), outcome codes and each model's stored score, one entry per pick of
    the run, in one order."""

    labels: NDArray[np.bool_]
    outcomes: NDArray[np.int64]
    scores: dict[str, NDArray[np.float64]]


def read_run_scores(
    lake: Lake, rows: RunRows, models: Sequence[str], *, predictions: Lake | None = None
) -> RunScores | None:
    """The stored scores of ``models`` on the picks of ``rows``' run, or None where the stored
    predictions no longer give the run's picks (then the figures that need them are left out).

    The picks, split and labels come from ``lake`` (the snapshot the run read); the scores from
    ``predictions`` (default ``lake``): a run stores the predictions it scored after the snapshot it
    read, so they are found in the latest lake."""
    scored = predictions if predictions is not None else lake
    if rows.split:
        members = [str(p) for p in read_split(lake, rows.split, role=rows.role).column("pick_id").to_pylist()]
    else:
        members = [str(p) for p in lake.table("picks", columns=["pick_id"]).column("pick_id").to_pylist()]
    found = {mid: scores_of(scored, mid, members) for mid in models}
    common = [p for p in members if all(p in s for s in found.values())]
    base = rows.get(rows.baseline_id, "auc", method="delong")
    if not common or base is None or len(common) != base.n:
        return None
    labels, outcomes, _ = labels_of(lake, common)
    if int(labels.sum()) != base.n_success:
        return None
    return RunScores(
        labels, outcomes, {m: np.array([found[m][p] for p in common], np.float64) for m in models}
    )
