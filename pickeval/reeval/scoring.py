"""Scoring one checkpoint on the frozen test picks: a task the executor runs here, in a pool worker
or as a Ray task. It returns scores (the caller writes them) or the reason the checkpoint is broken,
and never raises for a broken checkpoint, so the others go on."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pickeval.engine import NULL_PROGRESS
from pickeval.errors import LakeError, PickevalError
from pickeval.models.predict import score_problem

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.engine import Progress
    from pickeval.lake import Lake
    from pickeval.models.contract import ModelInfo

__all__ = ["ScoreResult", "ScoreTask", "ScoredModel", "check_scores", "score_checkpoint"]


@dataclass(frozen=True)
class ScoreTask:
    lake: str
    path: str
    checkpoint_id: str
    split: str
    role: str = "test"


@dataclass(frozen=True)
class ScoreResult:
    checkpoint_id: str
    info: ModelInfo | None
    pick_ids: list[str] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    error: str = ""
    lake_side: bool = False  # the error lies in the lake (a damaged file, missing inputs), not the checkpoint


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
    from pickeval.lake import Lake
    from pickeval.models.predict import load_model
    from pickeval.splits import read_split

    progress.start(1, Path(task.path).name)
    info = None
    try:
        model = load_model(Path(task.path))
        info = model.info
        lake = Lake(task.lake)
        asked = [str(p) for p in read_split(lake, task.split, role=task.role).column("pick_id").to_pylist()]
        ids, scores = model.predict(lake, asked)
        problem = check_scores(info, asked, ids, scores)
        if problem:
            # Nothing scored at all: the test picks' inputs are missing from the lake.
            return ScoreResult(task.checkpoint_id, info, error=problem, lake_side=not len(ids))
        values = np.asarray(scores, np.float64)
        return ScoreResult(task.checkpoint_id, info, list(ids), values.tolist())
    except PickevalError as err:
        return ScoreResult(task.checkpoint_id, info, error=str(err), lake_side=isinstance(err, LakeError))
    except Exception as err:  # a broken checkpoint may fail anywhere in its kind's loader
        return ScoreResult(task.checkpoint_id, info, error=f"{task.path}: {type(err).__name__}: {err}")
    finally:
        progress.finish()


class ScoredModel:
    """A model whose scores were computed elsewhere (a worker): what `predict` and `evaluate_models`
    take as a model, so the scores are written by this process, under the lake's lock."""

    def __init__(self, info: ModelInfo, pick_ids: Sequence[str], scores: Sequence[float]) -> None:
        self._info = info
        self._scores = dict(zip(pick_ids, scores, strict=True))

    @property
    def info(self) -> ModelInfo:
        return self._info

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        ids = [p for p in pick_ids if p in self._scores]
        return ids, np.array([self._scores[p] for p in ids], np.float64)
