"""Every candidate of the scene the cell just rendered, scored by a model as the lake path would score it.

The scene is turned into what ingest would have written (`SceneObservation`, one `Pick` per candidate
with the candidate's fields rounded to the float32 of the log) and the expert features come from
`pickeval.features.expert.scene_features`, the very code ``pickeval features`` runs over the lake
(`pick_features` is it for one pick), with the scene's shared work (`SceneContext`) done once. So a
candidate executed in the closed loop has the features, and the score, that ``pickeval features`` and
``pickeval predict`` give its pick after ingest.

Scorers by model kind: ``picker`` (the candidate's logged score: the standard policy), ``oracle`` (the
cell's per-candidate ``p_success``: it reads the truth, as it does over the lake), ``shallow`` (the
checkpoint's probability from the expert features). A ``deep`` checkpoint is refused in one line: it
needs crops of every candidate, which the closed loop does not compute.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import numpy as np

from pickeval.errors import ConfigError, ModelError
from pickeval.features.config import FeatureConfig
from pickeval.features.depth import depth_to_mm
from pickeval.features.expert import scene_features
from pickeval.features.registry import FEATURE_NAMES
from pickeval.features.scene import SceneContext, SceneObservation
from pickeval.features.tasks import pick_from_row
from pickeval.models.builtin import BUILTIN_MODELS
from pickeval.models.checkpoint import read_checkpoint
from pickeval.models.contract import FeatureMatrix
from pickeval.models.shallow import ShallowModel

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from pickeval.features.scene import Pick
    from pickeval.sim.policy import SceneView

__all__ = [
    "CandidateScorer",
    "ClosedLoopModelError",
    "OracleScorer",
    "PickerScorer",
    "ShallowScorer",
    "candidate_features",
    "candidate_picks",
    "load_scorer",
    "scene_observation",
]


class ClosedLoopModelError(ModelError, ConfigError):
    """A model that cannot run as the cell's picker: the caller's to fix (another model), exit 2."""


def _f32(value: float) -> float:
    return float(np.float32(value))


def scene_id_of(view: SceneView) -> str:
    return f"scene-{view.index}"


def scene_observation(view: SceneView) -> SceneObservation:
    """The scene as ingest writes it and the features read it: images, segments (confidence as the
    log's float32), intrinsics."""
    classes = {int(i): int(c) for i, c in zip(view.segment_ids, view.segment_class, strict=True)}
    confidences = {int(i): _f32(c) for i, c in zip(view.segment_ids, view.segment_confidence, strict=True)}
    return SceneObservation(
        scene_id=scene_id_of(view),
        intrinsics=view.camera,
        rgb=view.rgb,
        depth_mm=depth_to_mm(view.depth_mm),
        instances=view.instances,
        segment_class=classes,
        segment_confidence=confidences,
    )


def candidate_picks(view: SceneView) -> list[Pick]:
    """Each candidate as the ``picks`` row of its execution reads, through the lake path's own reader
    of such a row (`pickeval.features.tasks.pick_from_row`): the log's float32 values."""
    cups = np.asarray(view.cups, dtype=np.float32).astype(np.float64)
    scene_id = scene_id_of(view)
    return [
        pick_from_row(
            {
                "pick_id": f"{scene_id}/{c.index}",
                "scene_id": scene_id,
                "target_instance_id": c.target_instance_id,
                "pixel_u": _f32(c.pixel_u),
                "pixel_v": _f32(c.pixel_v),
                "z": _f32(c.point[2]),
                "approach_x": _f32(c.approach[0]),
                "approach_y": _f32(c.approach[1]),
                "approach_z": _f32(c.approach[2]),
                "wrist_rotation": _f32(c.wrist_rotation),
                "cup_mask": c.cup_mask,
                "score": _f32(c.score),
                "cup_x": cups[:, 0].tolist(),
                "cup_y": cups[:, 1].tolist(),
                "cup_radius": _f32(view.cup_radius_m),
            }
        )
        for c in view.candidates
    ]


def candidate_features(view: SceneView, config: FeatureConfig) -> FeatureMatrix:
    """The expert features of every candidate of ``view`` (rows in candidate order), by the lake's code."""
    obs = scene_observation(view)
    ctx = SceneContext.from_observation(obs, config)
    picks = candidate_picks(view)
    rows = scene_features(picks, obs, ctx, config)
    values = np.array([[r.values[n] for n in FEATURE_NAMES] for r in rows], dtype=np.float32)
    return FeatureMatrix(
        [p.pick_id for p in picks], values.reshape(len(rows), len(FEATURE_NAMES)), FEATURE_NAMES
    )


class CandidateScorer(Protocol):
    """Scores the candidates of one scene; higher is better (NaN: cannot score it)."""

    @property
    def reads_truth(self) -> bool: ...
    def scores(self, view: SceneView) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class PickerScorer:
    """The engineered picker's score, as logged (float32): its argmax is the standard policy."""

    reads_truth: bool = False

    def scores(self, view: SceneView) -> NDArray[np.float64]:
        return np.array([c.score for c in view.candidates], dtype=np.float32).astype(np.float64)


@dataclass(frozen=True)
class OracleScorer:
    """The cell's true success probability of every candidate."""

    reads_truth: bool = True

    def scores(self, view: SceneView) -> NDArray[np.float64]:
        if view.truth is None:
            msg = "the oracle scores by the cell's per-candidate truth, and the cell gave none"
            raise ModelError(msg)
        return np.asarray(view.truth.p_success, dtype=np.float64)


@dataclass(frozen=True)
class ShallowScorer:
    """A shallow checkpoint's probability of success from the candidates' expert features."""

    model: ShallowModel
    feature_config: FeatureConfig = field(default_factory=FeatureConfig)
    reads_truth: bool = False

    def scores(self, view: SceneView) -> NDArray[np.float64]:
        matrix = candidate_features(view, self.feature_config)
        columns = [FEATURE_NAMES.index(n) for n in self.model.config.features]
        inputs = FeatureMatrix(matrix.pick_ids, matrix.values[:, columns], tuple(self.model.config.features))
        return self.model.probabilities(inputs)


def checkpoint_folder(ref: str | Path) -> Path | None:
    """The checkpoint folder ``ref`` names, None for a built-in model (``picker``, ``oracle``)."""
    if isinstance(ref, str) and ref in BUILTIN_MODELS:
        return None
    folder = Path(ref)
    if not folder.is_dir():
        builtins = ", ".join(BUILTIN_MODELS)
        msg = f"--policy model:{ref}: neither a built-in model ({builtins}) nor a checkpoint folder"
        raise ClosedLoopModelError(msg)
    return folder


def load_scorer(ref: str | Path, *, feature_config: FeatureConfig | None = None) -> CandidateScorer:
    """The scorer of a built-in model (``picker``, ``oracle``) or a checkpoint folder."""
    folder = checkpoint_folder(ref)
    if folder is None:
        return PickerScorer() if ref == "picker" else OracleScorer()
    kind = read_checkpoint(folder).kind
    if kind == "shallow":
        return ShallowScorer(ShallowModel.load(folder), feature_config or FeatureConfig())
    if kind in ("deep", "fused"):
        msg = (
            f"--policy model:{folder}: a {kind} checkpoint cannot pick in the cell yet (it needs crops of "
            "every candidate, which the closed loop does not compute); run a shallow checkpoint, picker "
            "or oracle"
        )
        raise ClosedLoopModelError(msg)
    msg = f"--policy model:{folder}: model kind {kind!r} cannot pick in the cell; upgrade pickeval"
    raise ClosedLoopModelError(msg)
