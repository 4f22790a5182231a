"""The shallow model: gradient-boosted trees (XGBoost) on the expert features.

Missing features stay missing (NaN, XGBoost learns a default direction per split); ``semantic_class``
is categorical. Failures are the minority class, so successes are weighted by
``n_failures / n_successes`` (``scale_pos_weight``) while training; that multiplies the learned odds of
success by the same factor, and the prediction divides it back out (a shift of the margin by its
logarithm), so scores are probabilities again and the ranking is untouched. Training stops early when
the validation AUC has not improved for ``early_stopping_rounds`` rounds, and keeps the best round.

The checkpoint holds ``model.json`` (XGBoost's JSON model format), ``training-picks.parquet`` (the
picks it was fitted and early-stopped on) and ``pickeval-model.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import pyarrow.compute as pc

from pickeval.config import Range, check_fields, dumps_toml, load_config, loads_config
from pickeval.engine import NULL_PROGRESS
from pickeval.errors import ConfigError, ModelError
from pickeval.features.registry import FEATURE_NAMES, FEATURE_SET_VERSION, FEATURES_SCHEMA
from pickeval.lake import Lake
from pickeval.metrics import brier_score_loss, log_loss, roc_auc_score
from pickeval.models.checkpoint import (
    CheckpointMeta,
    OutputExistsError,
    check_new_checkpoint_folder,
    read_checkpoint,
    write_checkpoint,
)
from pickeval.models.contract import FeatureMatrix, ModelInfo, check_inputs, feature_matrix, labels_of
from pickeval.models.training_picks import TrainingPicks, read_training_picks
from pickeval.models.xgb_json import check_xgboost_model
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    import xgboost as xgb
    from numpy.typing import NDArray

    from pickeval.engine import Progress

__all__ = ["ShallowConfig", "ShallowModel", "load_shallow_config", "train_shallow"]

WEIGHTS_FILE = "model.json"


@dataclass(frozen=True)
class ShallowConfig:
    """Hyper-parameters of the shallow model; a TOML file holds them at top level or under [shallow]."""

    name: str = "shallow"
    features: tuple[str, ...] = FEATURE_NAMES  # a subset of the expert features, never other columns
    n_estimators: Annotated[int, Range(1, 100_000)] = 2000  # upper bound; early stopping picks the round
    learning_rate: Annotated[float, Range(0, 1, min_open=True)] = 0.03
    max_depth: Annotated[int, Range(1, 16)] = 4
    min_child_weight: Annotated[float, Range(0, 1e6)] = 2.0
    subsample: Annotated[float, Range(0, 1, min_open=True)] = 0.8
    colsample_bytree: Annotated[float, Range(0, 1, min_open=True)] = 0.8
    reg_lambda: Annotated[float, Range(0, 1e6)] = 1.0
    reg_alpha: Annotated[float, Range(0, 1e6)] = 0.0
    max_cat_to_onehot: Annotated[int, Range(1, 64)] = 4
    class_balance: Literal["scale_pos_weight", "none"] = "scale_pos_weight"
    early_stopping_rounds: Annotated[int, Range(1, 10_000)] = 100
    seed: int = 0  # fixed, reported; never searched to make the model win
    threads: Annotated[int, Range(1, 256)] = 2

    def __post_init__(self) -> None:
        check_fields(self)
        try:
            check_inputs("features", self.features)
        except ModelError as err:
            raise ConfigError(f"ShallowConfig.features: {err}") from err
        if not self.features:
            msg = "features is empty; list expert features (`pickeval features --list`)"
            raise ConfigError(msg)

    def xgb_params(self, scale_pos_weight: float) -> dict[str, Any]:
        return {
            "objective": "binary:logistic",
            "eval_metric": "auc",
            "tree_method": "hist",
            "learning_rate": self.learning_rate,
            "max_depth": self.max_depth,
            "min_child_weight": self.min_child_weight,
            "subsample": self.subsample,
            "colsample_bytree": self.colsample_bytree,
            "reg_lambda": self.reg_lambda,
            "reg_alpha": self.reg_alpha,
            "max_cat_to_onehot": self.max_cat_to_onehot,
            "scale_pos_weight": scale_pos_weight,
            "seed": self.seed,
            "nthread": self.threads,
        }


def load_shallow_config(
    source: Path | str | ShallowConfig | None = None, *, overrides: Mapping[str, object] | None = None
) -> ShallowConfig:
    return load_config(ShallowConfig, source or ShallowConfig(), overrides=overrides, table="shallow")


def _dmatrix(matrix: FeatureMatrix, labels: NDArray[np.bool_] | None, threads: int) -> xgb.DMatrix:
    import xgboost as xgb

    types = ["c" if c else "q" for c in matrix.categorical]
    return xgb.DMatrix(
        matrix.values,
        label=None if labels is None else labels.astype(np.float32),
        missing=np.nan,
        feature_names=list(matrix.names),
        feature_types=types,
        enable_categorical=True,
        nthread=threads,
    )


def _sigmoid(x: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free logistic
    return out


class ShallowModel:
    """A trained shallow model; `fit` trains one, `load` reads a checkpoint."""

    def __init__(
        self,
        booster: xgb.Booster,
        meta: CheckpointMeta,
        config: ShallowConfig,
        training_picks: TrainingPicks,
    ) -> None:
        self._booster = booster
        self.meta = meta
        self.config = config
        self.training_picks = training_picks  # fitted on / early-stopped on; unknown for old checkpoints

    @property
    def info(self) -> ModelInfo:
        return ModelInfo(
            model_id=self.meta.content_hash,
            name=self.meta.name,
            kind="shallow",
            score_kind="probability",
            feature_set_version=self.meta.feature_set_version,
            split=self.meta.split,
        )

    # --- training -----------------------------------------------------------------------------------
    @classmethod
    def fit(
        cls, lake: Lake, *, split: str, config: ShallowConfig | None = None, progress: Progress | None = None
    ) -> ShallowModel:
        """Train on the ``train`` role of ``split``, stopping early on its ``validation`` role;
        ``progress`` hears every boosting round."""
        import xgboost as xgb

        config = config or ShallowConfig()
        roles = read_split(lake, split)
        data = {}
        for role in ("train", "validation"):
            ids = roles.filter(pc.field("role") == role).column("pick_id").to_pylist()
            matrix = feature_matrix(lake, ids, names=config.features)
            labels = labels_of(lake, matrix.pick_ids)[0]
            if labels.size == 0 or labels.all() or not labels.any():
                msg = (
                    f"split {split!r}: the {role} role holds {labels.size} picks with features and needs "
                    "successes and failures; run `pickeval features` or choose a split with more picks"
                )
                raise ModelError(msg)
            data[role] = (matrix, labels)
        (train_x, train_y), (val_x, val_y) = data["train"], data["validation"]
        n_pos = int(train_y.sum())
        weight = (train_y.size - n_pos) / n_pos if config.class_balance == "scale_pos_weight" else 1.0
        dtrain = _dmatrix(train_x, train_y, config.threads)
        dval = _dmatrix(val_x, val_y, config.threads)
        bar = progress if progress is not None else NULL_PROGRESS
        bar.start(config.n_estimators, f"train {config.name} ({train_y.size} picks, rounds)")
        booster = xgb.train(
            config.xgb_params(weight),
            dtrain,
            num_boost_round=config.n_estimators,
            evals=[(dval, "validation")],
            early_stopping_rounds=config.early_stopping_rounds,
            verbose_eval=False,
            callbacks=[_rounds(bar)],
        )
        best = int(booster.best_iteration)
        bar.finish(f"best round {best}")  # numbered as `train shallow` prints it
        booster = booster[: best + 1]  # keep the best round only: what is saved is what was validated
        meta = CheckpointMeta(
            kind="shallow",
            name=config.name,
            config_toml=dumps_toml(config),
            feature_set_version=FEATURE_SET_VERSION,
            crop_set_version=None,
            split=split,
            training_sources=tuple(sorted(lake.manifest.committed_ids())),
            validation={},
            extra={
                "best_iteration": best,
                "scale_pos_weight": weight,
                "n_train": int(train_y.size),
                "n_validation": int(val_y.size),
                "features": list(train_x.names),
            },
        )
        model = cls(booster, meta, config, TrainingPicks.of(train_x.pick_ids, val_x.pick_ids))
        val_p = model._probabilities(val_x)
        metrics = {
            "auc": roc_auc_score(val_y, val_p),
            "log_loss": log_loss(val_y, val_p),
            "brier": brier_score_loss(val_y, val_p),
            "n": float(val_y.size),
        }
        model.meta = CheckpointMeta(**{**meta.__dict__, "validation": metrics})
        return model

    # --- prediction ---------------------------------------------------------------------------------
    def _probabilities(self, matrix: FeatureMatrix) -> NDArray[np.float64]:
        if matrix.values.shape[0] == 0:
            return np.empty(0, np.float64)
        margin = self._booster.predict(_dmatrix(matrix, None, self.config.threads), output_margin=True)
        weight = float(self.meta.extra.get("scale_pos_weight", 1.0))
        return _sigmoid(margin.astype(np.float64) - math.log(weight))

    def probabilities(self, matrix: FeatureMatrix) -> NDArray[np.float64]:
        """The probability of success of each row of ``matrix`` (columns ``config.features``), for inputs
        that do not come from the lake (a candidate the closed loop scores, `pickeval.loop`)."""
        if matrix.names != tuple(self.config.features):
            msg = f"model {self.meta.name} reads {len(self.config.features)} features in its own order"
            raise ModelError(msg)
        return self._probabilities(matrix)

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        self._check_lake(lake)
        matrix = feature_matrix(lake, pick_ids, names=self.config.features)
        return matrix.pick_ids, self._probabilities(matrix)

    def _check_lake(self, lake: Lake) -> None:
        features = lake.table("features", columns=["feature_set_version"], schema=FEATURES_SCHEMA)
        versions = set(features.column(0).unique().to_pylist())
        wanted = self.meta.feature_set_version
        if versions and wanted not in versions:
            msg = (
                f"model {self.meta.name} ({self.meta.content_hash[:12]}) was trained on feature set "
                f"v{wanted}, the lake {lake.path} holds v{', v'.join(map(str, sorted(versions)))}: run "
                f"`pickeval features --lake {lake.path}` with a pickeval of feature set v{wanted}, or "
                "retrain "
                f"(`pickeval train shallow --lake {lake.path} --split {self.meta.split} --out NEW_DIR`)"
            )
            raise ModelError(msg)

    # --- checkpoints --------------------------------------------------------------------------------
    def save(self, out: Path | str) -> CheckpointMeta:
        folder = Path(out)
        if (folder / "pickeval-model.json").exists() or (folder.exists() and any(folder.iterdir())):
            msg = f"{folder}: not empty; pass a new folder for the checkpoint (--out)"
            raise OutputExistsError(msg)
        folder.mkdir(parents=True, exist_ok=True)
        self._booster.save_model(str(folder / WEIGHTS_FILE))
        self.meta = write_checkpoint(folder, self.meta, [WEIGHTS_FILE], training_picks=self.training_picks)
        return self.meta

    @classmethod
    def load(cls, path: Path | str) -> ShallowModel:
        """Read a checkpoint; `ModelError` when it is tampered, of another format or feature set."""
        import xgboost as xgb

        folder = Path(path)
        meta = read_checkpoint(folder, weights=[WEIGHTS_FILE])
        if meta.kind != "shallow":
            msg = f"{folder}: a {meta.kind!r} checkpoint, not a shallow one"
            raise ModelError(msg)
        if meta.feature_set_version != FEATURE_SET_VERSION:
            msg = (
                f"{folder}: trained on feature set v{meta.feature_set_version}, this pickeval computes "
                f"v{FEATURE_SET_VERSION}; retrain it (`pickeval train shallow --lake LAKE --split "
                f"{meta.split} --out NEW_DIR`) after `pickeval features --lake LAKE`"
            )
            raise ModelError(msg)
        try:
            config = loads_config(ShallowConfig, meta.config_toml, origin=f"{folder}/pickeval-model.json")
        except ConfigError as err:
            raise ModelError(f"{folder}: its config no longer loads ({err}); retrain it") from err
        retrain = f"retrain it (`pickeval train shallow --lake LAKE --split {meta.split} --out NEW_DIR`)"
        raw = check_xgboost_model(folder / WEIGHTS_FILE, features=len(config.features), fix=retrain)
        booster = xgb.Booster()
        try:
            booster.load_model(raw)
        except xgb.core.XGBoostError as err:
            msg = f"{folder / WEIGHTS_FILE}: XGBoost cannot read it ({str(err).splitlines()[0]}); retrain"
            raise ModelError(msg) from err
        booster.set_param({"nthread": config.threads})
        return cls(booster, meta, config, read_training_picks(folder, meta.files))


def _rounds(bar: Progress) -> xgb.callback.TrainingCallback:
    """An XGBoost callback telling ``bar`` of every round, with the validation metric."""
    import xgboost as xgb

    class Rounds(xgb.callback.TrainingCallback):
        def after_iteration(self, model: Any, epoch: int, evals_log: Any) -> bool:
            metrics = evals_log.get("validation", {})
            bar.advance(1, ", ".join(f"validation {m} {float(v[-1]):.4f}" for m, v in metrics.items() if v))
            return False  # never stops training: early stopping is XGBoost's

    return Rounds()


def train_shallow(
    lake: Lake | Path | str,
    *,
    split: str,
    out: Path | str,
    config: ShallowConfig | Path | str | None = None,
    progress: Progress | None = None,
) -> ShallowModel:
    """Train the shallow model on ``split`` of ``lake`` and save its checkpoint to ``out``."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    settings = config if isinstance(config, ShallowConfig) else load_shallow_config(config)
    folder = check_new_checkpoint_folder(out)  # refused before training, not after it
    model = ShallowModel.fit(store, split=split, config=settings, progress=progress)
    model.save(folder)
    return model
