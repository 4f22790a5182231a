"""Scoring one checkpoint on the frozen test picks: a task the executor runs here, in a pool worker
or as a Ray task. It returns scores and the checkpoint's training picks (the caller evaluates them
with `pickeval.evaluate.evaluate_predictions`, which writes them) or the reason the checkpoint is
broken, and never raises for a broken checkpoint, so the others go on."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pickeval.engine import NULL_PROGRESS
from pickeval.errors import LakeError, ModelError, PickevalError
from pickeval.evaluate import ModelScores
from pickeval.lake import Lake
from pickeval.models.predict import load_model, score_problem
from pickeval.models.training_picks import TrainingPicks, training_picks_of
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.engine import Progress
    from pickeval.models.contract import ModelInfo

__all__ = ["ScoreResult", "ScoreTask", "check_scores", "score_checkpoint"]


@dataclass(frozen=True)
class ScoreTask:
    lake: str
    path: str
    checkpoint_id: str
    split: str
    role: str = "test"
    pick_ids: tuple[str, ...] | None = None  # the role's picks, when the caller read the split once


@dataclass(frozen=True)
class ScoreResult:
    checkpoint_id: str
    info: ModelInfo | None
    pick_ids: list[str] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    error: str = ""
    lake_side: bool = False  # the error lies in the lake (a damaged file, missing inputs), not the checkpoint
    training_picks: TrainingPicks = field(default_factory=TrainingPicks.unknown)

    def model_scores(self) -> ModelScores:
        """The scores as `evaluate_predictions` takes them (a result without error only)."""
        if self.info is None:
            msg = f"checkpoint {self.checkpoint_id}: no scores to evaluate ({self.error or 'no model info'})"
            raise ModelError(msg)
        return ModelScores(self.info, dict(zip(self.pick_ids, self.scores, strict=True)), self.training_picks)


def check_scores(info: ModelInfo, asked: Sequence[str], ids: Sequence[str], scores: object) -> str:
    """Why these scores cannot be stored ('' when they can): those of
    :func:`pickeval.models.predict.score_problem`, or nothing scored."""
    problem = score_problem(info, asked, ids, scores)
    if problem:
        return problem
    values = np.asarray(scores)
    if values.size == 0:
        return (
            f"{info.name} ({info.model_id[:12]}): scored none of the {len(asked)} test picks; are its "
            "inputs in the lake "
            "(`pickeval features`, the feature set version it was trained on)?"
        )
    return ""


def score_checkpoint(task: ScoreTask, *, progress: Progress = NULL_PROGRESS) -> ScoreResult:
    """Load the checkpoint of ``task`` and score the test picks; a failure comes back as the result."""
    progress.start(1, Path(task.path).name)
    info = None
    try:
        model = load_model(Path(task.path))
        info = model.info
        lake = Lake(task.lake)
        asked = (
            list(task.pick_ids)
            if task.pick_ids is not None
            else [str(p) for p in read_split(lake, task.split, role=task.role).column("pick_id").to_pylist()]
        )
        if not asked:  # the lake's split, not the checkpoint: tried again next pass
            msg = f"split {task.split!r}: its {task.role} role holds no picks; nothing to score"
            return ScoreResult(task.checkpoint_id, info, error=msg, lake_side=True)
        ids, scores = model.predict(lake, asked)
        problem = check_scores(info, asked, ids, scores)
        if problem:
            # Nothing scored at all: the test picks' inputs are missing from the lake.
            return ScoreResult(task.checkpoint_id, info, error=problem, lake_side=not len(ids))
        values = np.asarray(scores, np.float64)
        return ScoreResult(
            task.checkpoint_id, info, list(ids), values.tolist(), training_picks=training_picks_of(model)
        )
    except PickevalError as err:
        return ScoreResult(task.checkpoint_id, info, error=str(err), lake_side=isinstance(err, LakeError))
    except Exception as err:  # a broken checkpoint may fail anywhere in its kind's loader
        return ScoreResult(task.checkpoint_id, info, error=f"{task.path}: {type(err).__name__}: {err}")
    finally:
        progress.finish()
