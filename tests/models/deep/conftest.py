"""The deep tests run torch on one thread: their tensors are tiny, and on a busy two-core machine
two threads mostly wait on each other (a tiny forward pass takes six times as long).

For the finetuning tests: the models' simulated lake with its scene images and 32-px crops (the
``tiny`` config's size), and a ``tiny`` model trained on it from random weights."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.features import FeatureConfig, compute_features
from tests.support.model_lake import COPIED, copy_lake, shared

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.models.deep.config import DeepConfig

try:
    import torch
except ImportError:  # the deep tests skip themselves (pytest.importorskip)
    pass
else:
    torch.set_num_threads(1)

CROP_SIZE = 32


def tiny_config(**overrides: object) -> DeepConfig:
    """The shipped ``tiny`` config, from random weights unless told otherwise."""
    from pickeval.models.deep.config import load_deep_config

    return load_deep_config("tiny", overrides={"finetune.init": "random", **overrides})


@pytest.fixture(scope="session")
def crops_lake(sim_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The base lake with scene images, split ``default`` and local crops of 32 px (padding 50)."""

    def make() -> Path:
        lake = copy_lake(
            sim_lake, tmp_path_factory.mktemp("deep") / "lake", tables=(*COPIED, "splits", "scene_images")
        )
        compute_features(lake, FeatureConfig(crop_size=CROP_SIZE, workers=1))
        return lake

    return shared("crops_lake", make)


@pytest.fixture(scope="session")
def tiny_checkpoint(crops_lake: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    def make() -> Path:
        from pickeval.models.deep.train import train_deep

        out = tmp_path_factory.mktemp("deep-checkpoints") / "tiny"
        train_deep(crops_lake, split="default", out=out, config=tiny_config())
        return out

    return shared("tiny_checkpoint", make)
