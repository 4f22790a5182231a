"""A small simulated lake with scene images and candidate truth, for the candidate features and
candidate predictions."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate

if TYPE_CHECKING:
    from pathlib import Path

CANDIDATE_SCENES = 10
# Four scenes a task: a run writes several files, as a lake's run would.
CANDIDATE_CONFIG = FeatureConfig(compute_crops=False, batch_picks=4)


def build_candidate_lake(root: Path) -> Path:
    """``CANDIDATE_SCENES`` simulated scenes of one cell, ingested, with the executed picks' features."""
    # The cell logs every candidate's truth too: the oracle scores candidates from it.
    cells = fleet_configs([load_cell_config("item-cell.toml")], cells=1)
    simulate([replace(c, candidate_truth=True) for c in cells], root / "logs", scenes=CANDIDATE_SCENES)
    ingest([root / "logs"], root / "lake", options=IngestOptions(workers=1))
    compute_features(root / "lake", CANDIDATE_CONFIG)
    return root / "lake"
