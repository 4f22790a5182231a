"""A checkpoint records exactly the picks it was fitted on and early-stopped on."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pickeval.lake import Lake
from pickeval.models import ShallowModel
from pickeval.models.checkpoint import read_checkpoint, read_checkpoint_training_picks
from pickeval.models.contract import feature_matrix
from pickeval.models.training_picks import TRAINING_PICKS_FILE
from pickeval.splits import read_split

if TYPE_CHECKING:
    from pathlib import Path


def test_the_shallow_checkpoint_records_its_training_and_validation_picks(
    sim_lake: Path, shallow_checkpoint: Path
) -> None:
    lake = Lake(sim_lake)
    meta = read_checkpoint(shallow_checkpoint)
    assert TRAINING_PICKS_FILE in meta.files  # hashed like a weight file
    picks = read_checkpoint_training_picks(shallow_checkpoint)
    assert picks.known
    for role, recorded in (("train", picks.train), ("validation", picks.validation)):
        members = read_split(lake, "default", role=role).column("pick_id").to_pylist()
        with_features = set(feature_matrix(lake, members).pick_ids)
        assert recorded == with_features and len(recorded) == meta.extra[f"n_{role}"]
    assert not picks.train & picks.validation
    assert ShallowModel.load(shallow_checkpoint).training_picks == picks
