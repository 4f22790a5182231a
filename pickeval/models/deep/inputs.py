"""Model inputs of one pick: its crops as normalised arrays, and its pick features as a vector.

Visual inputs (``float32``, channels first, ``image_size`` square):

- ``rgb``: ``(3, S, S)``, ``x / 255`` standardised with the ImageNet mean and deviation
  (`pickeval.models.deep.normalise.normalise_rgb`, as the pretraining's scenes);
- ``depth``: ``(1, S, S)``, millimetres standardised per crop over its valid pixels (the truncated
  standardisation of `pickeval.models.deep.normalise.standardise_depth`, as the pretraining's scenes;
  invalid pixels 0). The absolute height is not lost: the pick point's depth is a pick feature;
- ``pick_location``: ``(1, S, S)``, ``x / 255`` (square 1.0, cup footprints 0.5);
- ``semseg``: ``(S / 4, S / 4)`` ``int64`` class map (class + 1, 0 background), sampled at the centre
  of each 4 x 4 cell, as the official semseg adapter takes it.

Pick features (`PICK_COLUMNS` of ``picks``, `PICK_FEATURES` of ``features``, all on the model input
allow-list): the 3-D pick point, the approach direction, the wrist rotation as sine and cosine, the
activated cups as a 0/1 vector of ``max_cups`` (bits of ``cup_mask``) and the cups on target.
Standardised with the training picks' mean and deviation (kept in the checkpoint); missing values
become 0, the mean, plus a 0/1 flag per feature saying it was missing.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import torch

from pickeval.models.contract import check_inputs, feature_matrix
from pickeval.models.deep.normalise import normalise_rgb, standardise_depth

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.features.crops import CropSet
    from pickeval.lake import Lake

__all__ = [
    "PICK_COLUMNS",
    "PICK_FEATURES",
    "PickFeatures",
    "crop_arrays",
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
    crops: CropSet, modalities: Sequence[str], *, image_size: int
) -> dict[str, NDArray[np.generic]] | None:
    """The normalised inputs ``modalities`` of one pick's crops; ``None`` when one is missing (a scene
    without RGB or depth: such a pick cannot be scored by a model that needs it)."""
    out: dict[str, NDArray[np.generic]] = {}
    for name in modalities:
        if name == "rgb":
            if crops.rgb is None:
                return None
            out[name] = normalise_rgb(np.array(_resize(crops.rgb, image_size, nearest=False))).numpy()
        elif name == "depth":
            if crops.depth is None:
                return None
            depth = torch.from_numpy(_resize(crops.depth, image_size, nearest=True).astype(np.float32))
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

    def standardised(self, mean: NDArray[np.float32], std: NDArray[np.float32]) -> NDArray[np.float32]:
        """Standardised values with a missing flag per feature: ``(n, 2 * features)``."""
        missing = ~np.isfinite(self.values)
        z = np.where(missing, 0.0, (self.values - mean) / std).astype(np.float32)
        return np.concatenate([z, missing.astype(np.float32)], axis=1)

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
