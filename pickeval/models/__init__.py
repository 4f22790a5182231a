"""Models of pick success: one contract for every kind, checkpoints in open formats, predictions.

>>> make_split(lake, name="default")
>>> model = train_shallow(lake, split="default", out="ckpt/shallow")
>>> predict(lake, "ckpt/shallow", split="default")
>>> predict(lake, "picker")       # the engineered picker, the default baseline
>>> predict(lake, "oracle")       # the synthetic cell's own success probability: the ceiling

Inputs come from an allow-list only (`pickeval.models.contract`): no outcome-revealing column can
enter a model.
"""

from __future__ import annotations

from pickeval.models.builtin import BUILTIN_MODELS, OracleModel, PickerModel
from pickeval.models.candidate_store import read_candidate_predictions
from pickeval.models.checkpoint import CHECKPOINT_FORMAT_VERSION, CheckpointMeta, read_checkpoint
from pickeval.models.contract import (
    GROUP_ID_COLUMNS,
    INPUT_ALLOW_LIST,
    OUTCOME_COLUMNS,
    FeatureMatrix,
    Model,
    ModelInfo,
    check_inputs,
    feature_matrix,
    labels_of,
)
from pickeval.models.predict import ModelRef, PredictionReport, load_model, predict, read_predictions
from pickeval.models.shallow import ShallowConfig, ShallowModel, load_shallow_config, train_shallow

__all__ = [
    "BUILTIN_MODELS",
    "CHECKPOINT_FORMAT_VERSION",
    "GROUP_ID_COLUMNS",
    "INPUT_ALLOW_LIST",
    "OUTCOME_COLUMNS",
    "CheckpointMeta",
    "FeatureMatrix",
    "Model",
    "ModelInfo",
    "ModelRef",
    "OracleModel",
    "PickerModel",
    "PredictionReport",
    "ShallowConfig",
    "ShallowModel",
    "check_inputs",
    "feature_matrix",
    "labels_of",
    "load_model",
    "load_shallow_config",
    "predict",
    "read_candidate_predictions",
    "read_checkpoint",
    "read_predictions",
    "train_shallow",
]
