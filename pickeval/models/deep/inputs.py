"""Model inputs of one pick: its crops as normalised arrays, and its pick features as a vector.

Visual inputs (``float32``, channels first, ``image_size`` square):

- ``rgb``: ``(3, S, S)``, ``x / 255`` standardised with the ImageNet mean and deviation
  (`pickeval.models.deep.normalise.normalise_rgb`, as the pretraining's scenes);
- ``depth``: ``(1, S, S)``, millimetres standardised per crop over its valid pixels (the truncated
  standardisation of `pickeval.models.deep.normalise.standardise_depth`, as the pretraining's scenes;
  invalid pixels 0). The absolute height is not lost: the pick point's depth is a pick feature;
- ``pick_location``: ``(1, S, S)``, ``x / 255`` (square 1.0, cup footprints 0.5);
- ``native``: ``(4, S, S)``, the native view's RGB normalised as ``rgb`` (never resized: its crop
  size is the image size) and the inside-the-image mask (1 inside, 0 the border's padding);
- ``semseg``: ``(S / 4, S / 4)`` ``int64`` class map (class + 1, 0 background), sampled at the centre
  of each 4 x 4 cell, as the official semseg adapter takes it.

Pick features (`PICK_COLUMNS` of ``picks``, `PICK_FEATURES` of ``features``, all on the model input
allow-list): the 3-D pick point, the approach direction, the wrist rotation as sine and cosine, the
activated cups as a 0/1 vector of ``max_cups`` (bits of ``cup_mask``) and the cups on target.
Standardised with the training picks' mean and deviation (kept in the checkpoint); missing values
become 0, the mean, plus a 0/1 flag per feature saying it was missing.

The fused model (``kind = "fused"``) appends the expert features of ``fused.features`` (the shallow
model's inputs, read through the same allow-list check, `feature_matrix`) to that vector, a
categorical one as one 0/1 column per class (`expert_feature_names`); they are standardised and
flagged the same way, and the network routes them to its head (`pickeval.models.deep.net`).
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch

from pickeval.features.registry import FEATURES_BY_NAME
from pickeval.models.contract import check_inputs, feature_matrix
from pickeval.models.deep.normalise import (
    normalise_rgb,
    normalise_rgb_lut,
    standardise_depth,
    standardise_depth_mm,
)
from pickeval.schemas.classes import SEMANTIC_CLASSES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.features.crops import CropSet
    from pickeval.lake import Lake
    from pickeval.models.deep.config import DeepConfig

__all__ = [
    "PICK_COLUMNS",
    "PICK_FEATURES",
    "PickFeatures",
    "crop_arrays",
    "expert_feature_names",
    "expert_width",
    "model_feature_names",
    "model_features",
    "model_parts",
    "native_input",
    "pick_feature_names",
    "pick_features",
]

SEMSEG_STRIDE = 4
PICK_COLUMNS: tuple[str, ...] = (
    "x",
    "y",
    "z",
    "approach_x",
    "approach_y",
    "approach_z",
    "wrist_rotation",
    "cup_mask",
)
PICK_FEATURES: tuple[str, ...] = ("cups_on_target",)


def _resize(image: NDArray[np.generic], size: int, *, nearest: bool) -> NDArray[np.generic]:
    if image.shape[0] == size and image.shape[1] == size:
        return image
    interpolation = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    out: NDArray[np.generic] = cv2.resize(image, (size, size), interpolation=interpolation)  # type: ignore[arg-type]
    return out


def crop_arrays(
    crops: CropSet, modalities: Sequence[str], *, image_size: int, fast: bool = False
) -> dict[str, NDArray[np.generic]] | None:
    """The normalised inputs ``modalities`` of one pick's crops; ``None`` when one is missing (a scene
    without RGB or depth: such a pick cannot be scored by a model that needs it). ``fast``: in numpy
    (`normalise_rgb_lut`, the same values; `standardise_depth_mm`, equal up to float32 rounding),
    several times quicker per crop than torch's small-tensor calls."""
    out: dict[str, NDArray[np.generic]] = {}
    for name in modalities:
        if name == "rgb":
            if crops.rgb is None:
                return None
            rgb = np.asarray(_resize(crops.rgb, image_size, nearest=False), dtype=np.uint8)
            out[name] = normalise_rgb_lut(rgb) if fast else normalise_rgb(np.array(rgb)).numpy()
        elif name == "depth":
            if crops.depth is None:
                return None
            resized = np.asarray(_resize(crops.depth, image_size, nearest=True), dtype=np.uint16)
            if fast:
                out[name] = standardise_depth_mm(resized)
                continue
            depth = torch.from_numpy(resized.astype(np.float32))
            out[name] = standardise_depth(depth[None]).numpy()
        elif name == "pick_location":
            image = _resize(crops.pick_location, image_size, nearest=True)
            out[name] = (image.astype(np.float32) / np.float32(255.0))[None]
        elif name == "semseg":
            semantic = _resize(crops.semantic, image_size, nearest=True)
            half = SEMSEG_STRIDE // 2
            out[name] = semantic[half::SEMSEG_STRIDE, half::SEMSEG_STRIDE].astype(np.int64)
        else:  # the config refuses other names
            msg = f"unknown modality {name!r}"
            raise ValueError(msg)
    return out


def native_input(
    crops: CropSet, inside: NDArray[np.uint8], *, fast: bool = False
) -> NDArray[np.float32] | None:
    """The ``native`` input of a native-variant crop: normalised RGB and the inside mask, ``(4, S, S)``;
    ``None`` when the scene had no RGB."""
    if crops.rgb is None:
        return None
    rgb: NDArray[np.float32] = (
        normalise_rgb_lut(np.asarray(crops.rgb, np.uint8))
        if fast
        else normalise_rgb(np.array(crops.rgb)).numpy()
    )
    return np.concatenate([rgb, inside.astype(np.float32)[None]], axis=0)


def pick_feature_names(max_cups: int) -> tuple[str, ...]:
    """Names of the raw pick-feature vector's entries (before the missing flags)."""
    return (
        "x",
        "y",
        "z",
        "approach_x",
        "approach_y",
        "approach_z",
        "wrist_sin",
        "wrist_cos",
        *(f"cup_{k}" for k in range(max_cups)),
        "cups_on_target",
    )


@dataclass(frozen=True)
class PickFeatures:
    """Raw pick-feature vectors of some picks (NaN missing), in ``pick_ids`` order."""

    pick_ids: list[str]
    values: NDArray[np.float32]

    def standardised(
        self, mean: NDArray[np.float32], std: NDArray[np.float32], *, parts: Sequence[int] = ()
    ) -> NDArray[np.float32]:
        """Standardised values with a missing flag per feature: ``(n, 2 * features)``, the values then
        the flags of each part (``parts``: the lengths of the leading parts; the rest is the last)."""
        missing = ~np.isfinite(self.values)
        z = np.where(missing, 0.0, (self.values - mean) / std).astype(np.float32)
        flags = missing.astype(np.float32)
        bounds = [0, *np.cumsum(parts).tolist(), self.values.shape[1]]
        return np.concatenate(
            [a[:, lo:hi] for lo, hi in itertools.pairwise(bounds) for a in (z, flags)], axis=1
        )

    def statistics(self) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Mean and deviation per feature over these picks (1 where it does not vary)."""
        with warnings.catch_warnings():  # an all-NaN column (no features rows) is allowed
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(self.values, axis=0)
            std = np.nanstd(self.values, axis=0)
        mean = np.nan_to_num(mean, nan=0.0).astype(np.float32)
        std = np.where(np.isfinite(std) & (std > 1e-6), std, 1.0).astype(np.float32)
        return mean, std


def pick_features(lake: Lake, pick_ids: Sequence[str], *, max_cups: int) -> PickFeatures:
    """The raw pick features of ``pick_ids`` (every one: a pick without a features row has NaN cups on
    target). Only allow-listed columns are read."""
    columns = check_inputs("picks", PICK_COLUMNS)
    rows = lake.table("picks", columns=["pick_id", *columns])
    rows = rows.filter(pc.is_in(rows["pick_id"], pa.array(list(pick_ids), pa.string())))
    index = {p: k for k, p in enumerate(rows.column("pick_id").to_pylist())}
    order = pa.array([index[p] for p in pick_ids], pa.int64())
    rows = rows.take(order)

    def column(name: str) -> NDArray[np.float64]:
        values: NDArray[np.float64] = rows.column(name).to_numpy(zero_copy_only=False).astype(np.float64)
        return values

    wrist = column("wrist_rotation")
    masks = np.array([m if m is not None else 0 for m in rows.column("cup_mask").to_pylist()], np.int64)
    cups = ((masks[:, None] >> np.arange(max_cups)[None, :]) & 1).astype(np.float64)
    expert = feature_matrix(lake, pick_ids, names=PICK_FEATURES)
    on_target = np.full(len(pick_ids), np.nan)
    at = {p: k for k, p in enumerate(expert.pick_ids)}
    for k, p in enumerate(pick_ids):
        if p in at:
            on_target[k] = expert.values[at[p], 0]
    values = np.column_stack(
        [
            *(column(c) for c in PICK_COLUMNS[:6]),
            np.sin(wrist),
            np.cos(wrist),
            cups,
            on_target,
        ]
    ).astype(np.float32)
    return PickFeatures(list(pick_ids), values)


def expert_feature_names(names: Sequence[str]) -> tuple[str, ...]:
    """Columns of the expert part of the fused model's vector: a categorical feature as one column per
    class (``semantic_class=3``), others as they are."""
    out: list[str] = []
    for name in names:
        if FEATURES_BY_NAME[name].kind == "categorical":
            out.extend(f"{name}={k}" for k in range(len(SEMANTIC_CLASSES)))
        else:
            out.append(name)
    return tuple(out)


def expert_features(lake: Lake, pick_ids: Sequence[str], names: Sequence[str]) -> NDArray[np.float32]:
    """The expert features ``names`` of ``pick_ids`` as `expert_feature_names` columns: NaN where a pick
    has no features row or the feature is missing (a missing class: NaN in each of its columns)."""
    matrix = feature_matrix(lake, pick_ids, names=names)  # the allow-list check of every model's input
    at = {p: k for k, p in enumerate(matrix.pick_ids)}
    rows = np.array([at.get(p, -1) for p in pick_ids], np.int64)
    values = np.full((len(pick_ids), matrix.values.shape[1]), np.nan, np.float32)
    values[rows >= 0] = matrix.values[rows[rows >= 0]]
    columns: list[NDArray[np.float32]] = []
    for k, name in enumerate(matrix.names):
        column = values[:, k]
        if FEATURES_BY_NAME[name].kind != "categorical":
            columns.append(column[:, None])
            continue
        classes = np.arange(len(SEMANTIC_CLASSES), dtype=np.float32)
        onehot = (column[:, None] == classes[None, :]).astype(np.float32)
        onehot[~np.isfinite(column)] = np.nan
        columns.append(onehot)
    return np.concatenate(columns, axis=1) if columns else np.empty((len(pick_ids), 0), np.float32)


def model_feature_names(config: DeepConfig) -> tuple[str, ...]:
    """Names of the raw vector a model of ``config`` reads (before the missing flags)."""
    names = pick_feature_names(config.finetune.max_cups)
    return names + expert_feature_names(config.fused.features) if config.kind == "fused" else names


def model_parts(config: DeepConfig) -> tuple[int, ...]:
    """The leading parts of the raw vector (`PickFeatures.standardised`): the pick features' length
    for a fused model, whose expert part comes last, values then flags, for the network to split."""
    return (len(pick_feature_names(config.finetune.max_cups)),) if config.kind == "fused" else ()


def expert_width(config: DeepConfig) -> int:
    """Entries of the network's feature input that are the expert features' (values and flags)."""
    return 2 * len(expert_feature_names(config.fused.features)) if config.kind == "fused" else 0


def model_features(lake: Lake, pick_ids: Sequence[str], config: DeepConfig) -> PickFeatures:
    """The raw vector of ``config``'s model: the pick features, and for a fused model the expert ones."""
    raw = pick_features(lake, pick_ids, max_cups=config.finetune.max_cups)
    if config.kind != "fused":
        return raw
    expert = expert_features(lake, pick_ids, config.fused.features)
    return PickFeatures(raw.pick_ids, np.concatenate([raw.values, expert], axis=1))
