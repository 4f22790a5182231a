"""A small simulated lake for the model, evaluation and SQL tests: two cells, features, no crops."""

from __future__ import annotations

import shutil
from concurrent.futures import ProcessPoolExecutor
from typing import TYPE_CHECKING

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.models import ShallowConfig
from pickeval.sim.config import CellConfig, load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate
from tests.support.once import shared

__all__ = ["COPIED", "FAST", "SCENES_PER_CELL", "build_lake", "copy_lake", "shared"]

if TYPE_CHECKING:
    from pathlib import Path

SCENES_PER_CELL = 150
# Tables a test lake copy needs; the scene images (most of the bytes) stay behind.
# Less patience keeps training quick on the small lake; the defaults are meant for real lakes.
FAST = ShallowConfig(early_stopping_rounds=20, n_estimators=300, learning_rate=0.1)
COPIED = ("picks", "scenes", "segments", "candidates", "sim_truth", "features", "manifest")


def _simulate(args: tuple[CellConfig, Path, int]) -> int:
    cfg, out, scenes = args
    return simulate([cfg], out, scenes=scenes)[0].scenes


def build_lake(root: Path, *, scenes: int = SCENES_PER_CELL) -> Path:
    """Simulate two cells (one process each), ingest them and compute the expert features."""
    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=2)
    logs = root / "logs"
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_simulate, [(cfg, logs, scenes) for cfg in configs]))
    lake = root / "lake"
    ingest([logs], lake, options=IngestOptions(workers=1))
    compute_features(lake, FeatureConfig(compute_crops=False, workers=1))
    return lake


def copy_lake(lake: Path, out: Path, *, tables: tuple[str, ...] = COPIED) -> Path:
    """A copy of ``lake`` with ``tables`` only (fast: no scene images)."""
    out.mkdir(parents=True, exist_ok=True)
    for name in tables:
        source = lake / name
        if source.is_dir():
            shutil.copytree(source, out / name)
        elif source.is_file():
            shutil.copy2(source, out / name)
    return out
