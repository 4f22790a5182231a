"""The deep model's checkpoint records the picks it was finetuned and early-stopped on."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pickeval.lake import Lake
from pickeval.models.checkpoint import read_checkpoint
from pickeval.models.deep.model import DeepModel
from pickeval.models.training_picks import TRAINING_PICKS_FILE
from pickeval.splits import read_split

if TYPE_CHECKING:
    from pathlib import Path


def test_the_deep_checkpoint_records_its_training_and_validation_picks(
    crops_lake: Path, tiny_checkpoint: Path
) -> None:
    meta = read_checkpoint(tiny_checkpoint)
    assert TRAINING_PICKS_FILE in meta.files
    picks = DeepModel.load(tiny_checkpoint).training_picks
    assert picks.known
    for role, recorded in (("train", picks.train), ("validation", picks.validation)):
        members = set(read_split(Lake(crops_lake), "default", role=role).column("pick_id").to_pylist())
        assert recorded <= members and len(recorded) == meta.extra[f"n_{role}"] > 0
