"""`DeepModel`: a finetuned pick-success network under the model contract, and its checkpoint.

The checkpoint folder holds ``model.safetensors`` (the whole network) and ``pickeval-model.json``
(`pickeval.models.checkpoint`, kind ``deep``): the config, the modalities and crop settings, the
feature and crop set versions, the training-data fingerprint, the validation metrics, the
standardisation of the pick features, and the shape of every tensor. Loading rebuilds the network
from the config and refuses, naming the fix, a checkpoint of another feature or crop set version or
one whose tensors do not fit the network this pickeval builds.

`predict` scores the picks that have a usable crops row of the model's crop settings (others are left
out, as the contract allows); successes were weighted by ``pos_weight`` in training, which multiplies
the learned odds, so the score divides it back out (like the shallow model) and is a probability.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from pickeval.config import loads_config
from pickeval.errors import ConfigError, ModelError
from pickeval.features.crops import CROP_SET_VERSION
from pickeval.features.registry import FEATURE_SET_VERSION
from pickeval.models.checkpoint import CheckpointMeta, OutputExistsError, read_checkpoint, write_checkpoint
from pickeval.models.contract import ModelInfo
from pickeval.models.deep.config import DeepConfig
from pickeval.models.deep.data import CropSelection, PickStream, loader, usable_for
from pickeval.models.deep.inputs import (
    PickFeatures,
    expert_width,
    model_feature_names,
    model_features,
    model_parts,
)
from pickeval.models.deep.net import PickSuccessNet, build_encoder, encoder_config
from pickeval.models.deep.training import autocast, pick_device, set_threads
from pickeval.models.safetensors_header import read_safetensors_header
from pickeval.models.training_picks import TrainingPicks, read_training_picks

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import NDArray

    from pickeval.lake import Lake

__all__ = ["KIND", "KINDS", "WEIGHTS_FILE", "DeepModel", "build_net"]

KIND = "deep"
KINDS = ("deep", "fused")  # the fused model is this network with the expert features in its head
WEIGHTS_FILE = "model.safetensors"


def build_net(config: DeepConfig) -> PickSuccessNet:
    """The untrained network of ``config`` (the encoder randomly initialised)."""
    settings = config.finetune
    encoder = build_encoder(
        encoder_config(config, settings.modalities, settings.image_size), stacked=settings.stacked
    )
    return PickSuccessNet(
        encoder,
        feature_dim=2 * len(model_feature_names(config)),
        settings=settings,
        expert_dim=expert_width(config),
        expert_embed_dim=config.fused.embed_dim,
    )


def _sigmoid(x: NDArray[np.float64]) -> NDArray[np.float64]:
    out: NDArray[np.float64] = 0.5 * (1.0 + np.tanh(0.5 * x))
    return out


class DeepModel:
    """A trained deep model; `load` reads a checkpoint folder, `save` writes one."""

    def __init__(
        self,
        net: PickSuccessNet,
        meta: CheckpointMeta,
        config: DeepConfig,
        training_picks: TrainingPicks,
    ) -> None:
        self.net = net
        self.meta = meta
        self.config = config
        self.training_picks = training_picks  # fitted on / early-stopped on; unknown for old checkpoints
        self.device = pick_device(config.device)
        self.net.to(self.device).eval()

    @property
    def info(self) -> ModelInfo:
        return ModelInfo(
            model_id=self.meta.content_hash,
            name=self.meta.name,
            kind=self.config.kind,
            score_kind="probability",
            feature_set_version=self.meta.feature_set_version,
            split=self.meta.split,
        )

    @property
    def selection(self) -> CropSelection:
        return CropSelection.of(self.config.finetune)

    def _standardise(self, raw: PickFeatures) -> NDArray[np.float32]:
        mean = np.array(self.meta.extra["feature_mean"], np.float32)
        std = np.array(self.meta.extra["feature_std"], np.float32)
        return raw.standardised(mean, std, parts=model_parts(self.config))

    def logits(
        self, lake: Lake, pick_ids: Sequence[str], scene_of: dict[str, str]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Raw logits of ``pick_ids`` (each with a usable crops row, see `usable_picks`) and which picks
        reached the network: one whose crops could not be read has no input (and a NaN logit); a NaN
        logit of one that did is the network's own."""
        settings = self.config.finetune
        features = self._standardise(model_features(lake, pick_ids, self.config))
        stream = PickStream(
            lake.path,
            pick_ids,
            scene_of,
            features,
            np.zeros(len(pick_ids), np.float32),
            settings,
            train=False,
            seed=self.config.seed,
            as_of=lake.as_of,  # an evaluation --as-of reads the crops of that snapshot
        )
        out = np.full(len(pick_ids), np.nan)
        fed = np.zeros(len(pick_ids), bool)
        self.net.eval()
        with torch.inference_mode():
            for batch in loader(stream, workers=self.config.workers):
                moved = batch.to(self.device)
                with autocast(self.device, bf16=self.config.bf16):
                    logit = self.net(moved.images, moved.features)
                out[batch.index.numpy()] = logit.float().cpu().numpy()
                fed[batch.index.numpy()] = True
        return out, fed

    def probabilities(self, logits: NDArray[np.float64]) -> NDArray[np.float64]:
        return _sigmoid(logits - math.log(float(self.meta.extra.get("pos_weight", 1.0))))

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        set_threads(self.config.threads)
        usable = usable_for(lake, self.config.finetune)
        ids = [p for p in dict.fromkeys(pick_ids) if p in usable]
        if not ids:
            return [], np.empty(0, np.float64)
        logits, fed = self.logits(lake, ids, usable)
        # Picks without input are left out; a NaN the network gave is returned, for `predict` to refuse
        # the checkpoint (it is broken) instead of reporting picks without inputs.
        kept = [p for p, k in zip(ids, fed, strict=True) if k]
        return kept, self.probabilities(logits[fed])

    # --- checkpoints --------------------------------------------------------------------------------
    def save(self, out: Path | str) -> CheckpointMeta:
        folder = Path(out)
        if folder.exists() and any(folder.iterdir()):
            msg = f"{folder}: not empty; pass a new folder for the checkpoint (--out)"
            raise OutputExistsError(msg)
        folder.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().cpu().contiguous() for k, v in self.net.state_dict().items()}
        save_file(state, str(folder / WEIGHTS_FILE))
        shapes = {k: list(v.shape) for k, v in sorted(state.items())}
        meta = CheckpointMeta(**{**self.meta.__dict__, "extra": {**self.meta.extra, "shapes": shapes}})
        self.meta = write_checkpoint(folder, meta, [WEIGHTS_FILE], training_picks=self.training_picks)
        return self.meta

    @classmethod
    def load(cls, path: Path | str) -> DeepModel:
        """Read a checkpoint; `ModelError` when it is tampered, of another version, or does not fit."""
        folder = Path(path)
        meta = read_checkpoint(folder, weights=[WEIGHTS_FILE])
        if meta.kind not in KINDS:
            hint = " (a pretraining: finetune it with --pretrained)" if meta.kind == "deep-pretrain" else ""
            msg = f"{folder}: a {meta.kind!r} checkpoint, not a deep pick-success model{hint}"
            raise ModelError(msg)
        retrain = f"retrain it (`pickeval train {meta.kind} --lake LAKE --split {meta.split} --out NEW_DIR`)"
        if meta.feature_set_version != FEATURE_SET_VERSION:
            msg = (
                f"{folder}: trained on feature set v{meta.feature_set_version}, this pickeval computes "
                f"v{FEATURE_SET_VERSION}; {retrain} after `pickeval features --lake LAKE`"
            )
            raise ModelError(msg)
        if meta.crop_set_version != CROP_SET_VERSION:
            msg = (
                f"{folder}: trained on crop set v{meta.crop_set_version}, this pickeval cuts crop set "
                f"v{CROP_SET_VERSION}; {retrain} after `pickeval features --lake LAKE`"
            )
            raise ModelError(msg)
        try:
            config = loads_config(DeepConfig, meta.config_toml, origin=f"{folder}/pickeval-model.json")
        except ConfigError as err:
            raise ModelError(f"{folder}: its config no longer loads ({err}); {retrain}") from err
        if config.kind != meta.kind:
            msg = f"{folder}: a {meta.kind!r} checkpoint whose config says kind = {config.kind!r}; {retrain}"
            raise ModelError(msg)
        weights = folder / WEIGHTS_FILE
        header = read_safetensors_header(weights, fix=retrain)
        with torch.device("meta"):  # the shapes the config builds, without memory or initialisation
            skeleton = build_net(config).state_dict()
        check_fits(
            {k: tuple(v.shape) for k, v in skeleton.items()},
            {k: shape for k, (_, shape) in header.items()},
            where=weights,
            fix=retrain,
        )
        check_standardisation(meta.extra, len(model_feature_names(config)), where=folder)
        net = build_net(config)
        try:
            state = load_file(str(weights))
        except (SafetensorError, OSError, ValueError) as err:
            msg = f"{weights}: not a readable safetensors file ({str(err).splitlines()[0]}); {retrain}"
            raise ModelError(msg) from err
        net.load_state_dict(state, strict=True)
        return cls(net, meta, config, read_training_picks(folder, meta.files))


def check_standardisation(extra: Mapping[str, Any], length: int, *, where: Path) -> None:
    """`ModelError` unless ``extra`` holds ``feature_mean`` and ``feature_std`` of ``length`` finite
    numbers (deviations positive): what `predict` standardises the pick features by."""
    for name in ("feature_mean", "feature_std"):
        values = extra.get(name)
        if (
            not isinstance(values, list)
            or len(values) != length
            or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in values
            )
            or (name == "feature_std" and not all(v > 0 for v in values))
        ):
            msg = (
                f"{where}/pickeval-model.json: extra.{name} is missing or not {length} finite numbers; "
                "the checkpoint is damaged, retrain it"
            )
            raise ModelError(msg)


def check_fits(
    expected: Mapping[str, tuple[int, ...]], stored: Mapping[str, tuple[int, ...]], *, where: Path, fix: str
) -> None:
    """`ModelError` listing the keys and shapes of ``stored`` that differ from ``expected``."""
    missing = sorted(expected.keys() - stored.keys())
    unexpected = sorted(stored.keys() - expected.keys())
    shapes = [
        f"{k} {stored[k]} vs {expected[k]}"
        for k in sorted(expected.keys() & stored.keys())
        if tuple(stored[k]) != tuple(expected[k])
    ]
    if missing or unexpected or shapes:
        parts = [
            f"missing {', '.join(missing[:5])}" if missing else "",
            f"unexpected {', '.join(unexpected[:5])}" if unexpected else "",
            f"shapes (stored vs built) {'; '.join(shapes[:5])}" if shapes else "",
        ]
        msg = (
            f"{where}: the weights do not fit the network its config builds in this pickeval "
            f"({'; '.join(p for p in parts if p)}); {fix}"
        )
        raise ModelError(msg)
