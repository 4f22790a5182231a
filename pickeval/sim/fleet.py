"""Simulate several cells into logs, one task per cell, and summarise their outcomes.

Every cell has its own seed and writes only under ``out/<cell_id>/``, so cells run in parallel
(:func:`pickeval.engine.run`) write the same logs as cells run one after the other."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from pickeval.engine import NULL_PROGRESS, Engine, Progress
from pickeval.engine import run as run_tasks
from pickeval.errors import ConfigError
from pickeval.schemas.formats import LogFormat
from pickeval.sim.cell import PickCell
from pickeval.sim.logwriter import WrittenLog, write_cell_log

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.sim.cell import Scene
    from pickeval.sim.config import CellConfig
    from pickeval.sim.policy import ScenePolicy


@dataclass
class CellSummary:
    """Outcome counts of one simulated cell and what was written for it."""

    cell_id: str
    policy: str
    catalogue: str
    scenes: int = 0
    outcomes: Counter[str] = field(default_factory=Counter)
    first_ns: int = 0
    last_ns: int = 0
    log: WrittenLog | None = None

    @property
    def successes(self) -> int:
        return self.outcomes["success"]

    @property
    def failures(self) -> int:
        return sum(n for code, n in self.outcomes.items() if code != "success")


def fleet_configs(configs: Sequence[CellConfig], *, cells: int) -> list[CellConfig]:
    """``cells`` copies of every config, with their own ``cell_id`` (suffix ``-1``, ``-2``...) and seed."""
    if cells < 1:
        msg = f"cells must be at least 1, got {cells}"
        raise ConfigError(msg)
    out = []
    for cfg in configs:
        if cells == 1:
            out.append(cfg)
            continue
        out.extend(
            replace(cfg, cell_id=f"{cfg.cell_id}-{k + 1}", seed=cfg.seed + 1000 * k) for k in range(cells)
        )
    ids = [c.cell_id for c in out]
    if len(set(ids)) != len(ids):
        msg = f"cell ids must be unique in one simulation, got {ids}"
        raise ConfigError(msg)
    return out


@dataclass(frozen=True)
class CellTask:
    """One cell to simulate: what :func:`simulate_cell` needs, picklable for a worker."""

    config: CellConfig
    out: Path
    scenes: int
    fmt: str
    split_size_mb: float
    policy: ScenePolicy | None = None  # instead of the config's policy (it must be picklable for a worker)


def simulate_cell(task: CellTask, *, progress: Progress = NULL_PROGRESS) -> CellSummary:
    """Run one cell and write its logs; ``progress`` advances by one per scene written."""
    cfg = task.config
    policy = task.policy.name if task.policy is not None else cfg.policy
    summary = CellSummary(cell_id=cfg.cell_id, policy=policy, catalogue=cfg.catalogue.name)

    def record(scene: Scene) -> None:
        summary.scenes += 1
        summary.first_ns = summary.first_ns or scene.stamp_ns
        summary.last_ns = scene.stamp_ns
        if scene.outcome is not None:
            summary.outcomes[scene.outcome.code_name] += 1
        progress.advance(1, cfg.cell_id)

    summary.log = write_cell_log(
        PickCell(cfg, policy=task.policy).run(task.scenes),
        task.out,
        config=cfg,
        fmt=task.fmt,
        split_size_mb=task.split_size_mb,
        on_scene=record,
    )
    return summary


def simulate(
    configs: Sequence[CellConfig],
    out: Path,
    *,
    scenes: int,
    fmt: str = LogFormat.ROS2_MCAP,
    split_size_mb: float = 512.0,
    workers: int = 1,
    engine: Engine = Engine.LOCAL,
    progress: Progress = NULL_PROGRESS,
    policy: ScenePolicy | None = None,
    spawn: bool = False,
) -> list[CellSummary]:
    """Run every cell for ``scenes`` scenes and write its logs under ``out/<cell_id>/``; summaries in
    the order of ``configs``. ``progress`` counts scenes of all cells. ``policy`` picks in every cell
    instead of the configs' policies (the closed loop, `pickeval.loop`); ``spawn`` starts the workers as
    fresh interpreters, for a policy whose model does not survive a fork (`pickeval.engine.run`)."""
    if scenes < 1:
        msg = f"scenes must be at least 1, got {scenes}"
        raise ConfigError(msg)
    tasks = [CellTask(cfg, out, scenes, fmt, split_size_mb, policy) for cfg in configs]
    progress.start(len(tasks) * scenes, "simulate")
    summaries = list(
        run_tasks(simulate_cell, tasks, workers=workers, engine=engine, progress=progress, spawn=spawn)
    )
    progress.finish()
    return summaries
