"""``pickeval simulate --policy model:CKPT``: cells that run a model as their picker, written as logs.

The cells are the configs' own (same seeds: the same totes and first scene as a logging run of the
seed), the model chooses each executed candidate (`ModelPolicy`), and the logs ingest like any other:
their picks give the policy's real rates, to set beside an off-policy estimate from logged data.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pickeval.engine import NULL_PROGRESS, Engine, Progress
from pickeval.loop.policy import load_policy
from pickeval.schemas.formats import LogFormat
from pickeval.sim.fleet import simulate

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.features.config import FeatureConfig
    from pickeval.sim.config import CellConfig
    from pickeval.sim.fleet import CellSummary

__all__ = ["simulate_closed_loop"]


def simulate_closed_loop(
    configs: Sequence[CellConfig],
    out: Path,
    *,
    model: str | Path,
    scenes: int,
    rule: str = "argmax",
    threshold: float | None = None,
    feature_config: FeatureConfig | None = None,
    fmt: str = LogFormat.ROS2_MCAP,
    split_size_mb: float = 512.0,
    workers: int = 1,
    engine: Engine = Engine.LOCAL,
    progress: Progress = NULL_PROGRESS,
) -> list[CellSummary]:
    """Run every cell for ``scenes`` scenes with ``model`` (a checkpoint folder, ``picker`` or
    ``oracle``) as its picker by ``rule``; logs under ``out/<cell_id>/``, summaries in config order.
    The configs' ``policy`` and its parameters are not read. On ``workers`` above 1 a checkpoint's
    cells run in spawned workers (`ModelPolicy.forks_safely`), each loading the model once."""
    policy = load_policy(model, rule=rule, threshold=threshold, feature_config=feature_config)
    return simulate(
        configs,
        out,
        scenes=scenes,
        fmt=fmt,
        split_size_mb=split_size_mb,
        workers=workers,
        engine=engine,
        progress=progress,
        policy=policy,
        spawn=not policy.forks_safely,
    )
