"""The built-in models: the engineered picker (the default baseline) and the oracle (the ceiling).

- ``picker``: the score the deployed picker logged with each pick. It needs no training. The picker's
  score is a hand-made ranking score, not a probability (it can fall below 0), so it is passed on
  unchanged (``score_kind = "ranking"``): every ranking metric sees exactly what the cell ranked by, and
  the evaluation skips calibration metrics for it instead of inventing a probability.
- ``oracle``: on a synthetic cell, the simulator's own success probability ``p_success`` of each pick
  (``sim_truth``), the Bayes ceiling no model can beat on average. It is evaluated beside the others to
  show the headroom left, and is never a training input or baseline: `pickeval.models.contract` keeps
  ``sim_truth`` off the input allow-list.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.errors import ModelError
from pickeval.models.contract import ModelInfo
from pickeval.models.training_picks import TrainingPicks

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.lake import Lake

__all__ = ["BUILTIN_MODELS", "OracleModel", "PickerModel"]


def _scores(
    lake: Lake, table: str, column: str, pick_ids: Sequence[str]
) -> tuple[list[str], NDArray[np.float64]]:
    rows = lake.table(table, columns=["pick_id", column])
    rows = rows.filter(pc.is_in(rows["pick_id"], pa.array(list(pick_ids), pa.string())))
    rows = rows.filter(pc.is_valid(rows[column]))
    values = rows.column(column).to_numpy(zero_copy_only=False).astype(np.float64)
    keep = np.isfinite(values)
    ids = np.array(rows.column("pick_id").to_pylist(), dtype=object)[keep]
    # One score per pick (a pick id seen twice would be a duplicate row of one source).
    _, first = np.unique(ids, return_index=True)
    first.sort()
    return ids[first].tolist(), values[keep][first]


@dataclass(frozen=True)
class PickerModel:
    """The engineered picker's logged score."""

    @property
    def info(self) -> ModelInfo:
        return ModelInfo(model_id="picker", name="picker", kind="picker", score_kind="ranking")

    @property
    def training_picks(self) -> TrainingPicks:
        return TrainingPicks()  # learned from no picks

    def fit(self, lake: Lake, *, split: str) -> PickerModel:
        """Nothing to learn: the picker is what the cell runs."""
        del lake, split
        return self

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        return _scores(lake, "picks", "score", pick_ids)


@dataclass(frozen=True)
class OracleModel:
    """The synthetic cell's true success probability; a ceiling, never an input."""

    @property
    def info(self) -> ModelInfo:
        return ModelInfo(model_id="oracle", name="oracle", kind="oracle", score_kind="probability")

    @property
    def training_picks(self) -> TrainingPicks:
        return TrainingPicks()  # the simulator's own probability: learned from no picks

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        if not lake.files("sim_truth"):
            msg = (
                f"{lake.path}: no sim_truth table; the oracle exists only for a lake of the synthetic cell "
                "(`pickeval simulate`), drop it from --models"
            )
            raise ModelError(msg)
        ids, scores = _scores(lake, "sim_truth", "p_success", pick_ids)
        return ids, np.clip(scores, 0.0, 1.0)


BUILTIN_MODELS: dict[str, PickerModel | OracleModel] = {"picker": PickerModel(), "oracle": OracleModel()}
