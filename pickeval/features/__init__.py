"""Expert features, crops, the pick-location image and crop augmentation.

Reads the lake's ``scenes``, ``scene_images``, ``segments`` and ``picks`` tables (never ``sim_truth``)
and writes two tables beside them, hive-partitioned like ``picks``:

- ``features``: one row per executed pick, the expert features of :data:`FEATURES` (see
  :mod:`pickeval.features.registry` for names, units and meanings) and ``nan_reason``.
- ``crops``: one row per pick and crop setting (see :mod:`pickeval.features.crop_table`).

Depth conventions for models are in :mod:`pickeval.features.depth`, the floor and tote estimate in
:mod:`pickeval.features.tote`, crop geometry in :mod:`pickeval.features.crops`, augmentation in
:mod:`pickeval.features.augment`; ``pickeval features --list`` prints the feature table.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pickeval.errors import LakeError

if TYPE_CHECKING:
    from pickeval.features.augment import CropAugmentation, augment_window, augmented_crops
    from pickeval.features.config import FeatureConfig, load_feature_config
    from pickeval.features.crop_table import CROPS_SCHEMA, decode_crop_row, native_sample
    from pickeval.features.crops import (
        CROP_SET_VERSION,
        CropSet,
        CropWindow,
        NativeSample,
        global_window,
        make_crops,
        square_window,
    )
    from pickeval.features.depth import normalise_depth
    from pickeval.features.pipeline import FeatureRunReport, compute_features
    from pickeval.features.registry import (
        FEATURE_NAMES,
        FEATURE_SET_VERSION,
        FEATURES,
        FEATURES_SCHEMA,
        Feature,
    )

# Names are imported on first use: the command line's help reads FeatureConfig's defaults, and must
# not wait for OpenCV and the pipeline to import (`pickeval --help` starts in well under 0.3 s).
_SOURCES: dict[str, tuple[str, ...]] = {
    "augment": ("CropAugmentation", "augment_window", "augmented_crops"),
    "config": ("FeatureConfig", "load_feature_config"),
    "crop_table": ("CROPS_SCHEMA", "decode_crop_row", "native_sample"),
    "crops": (
        "CROP_SET_VERSION",
        "CropSet",
        "CropWindow",
        "NativeSample",
        "global_window",
        "make_crops",
        "square_window",
    ),
    "depth": ("normalise_depth",),
    "pipeline": ("FeatureRunReport", "compute_features"),
    "registry": ("FEATURE_NAMES", "FEATURE_SET_VERSION", "FEATURES", "FEATURES_SCHEMA", "Feature"),
}
_LAZY: dict[str, str] = {name: module for module, names in _SOURCES.items() for name in names}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        msg = f"module {__name__!r} has no attribute {name!r}"
        raise AttributeError(msg)
    globals()[name] = value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "CROPS_SCHEMA",
    "CROP_SET_VERSION",
    "FEATURES",
    "FEATURES_SCHEMA",
    "FEATURE_NAMES",
    "FEATURE_SET_VERSION",
    "CropAugmentation",
    "CropSet",
    "CropWindow",
    "Feature",
    "FeatureConfig",
    "FeatureRunReport",
    "LakeError",
    "NativeSample",
    "augment_window",
    "augmented_crops",
    "compute_features",
    "decode_crop_row",
    "global_window",
    "load_feature_config",
    "make_crops",
    "native_sample",
    "normalise_depth",
    "square_window",
]
