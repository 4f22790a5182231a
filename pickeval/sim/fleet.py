"""Simulate several cells into logs, with a progress bar, and summarise their outcomes."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from pickeval.sim.cell import PickCell, Scene
from pickeval.sim.logwriter import WrittenLog, write_cell_log

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from pathlib import Path

    from pickeval.sim.config import CellConfig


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
        raise ValueError(msg)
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
        raise ValueError(msg)
    return out


def simulate_fleet(
    configs: Sequence[CellConfig],
    out: Path,
    *,
    scenes: int,
    fmt: str = "ros2-mcap",
    split_size_mb: float = 512.0,
    on_scene: Callable[[CellConfig, Scene], None] | None = None,
) -> list[CellSummary]:
    """Run every cell for ``scenes`` scenes and write its logs under ``out/<cell_id>/``."""
    if scenes < 1:
        msg = f"scenes must be at least 1, got {scenes}"
        raise ValueError(msg)
    summaries = []
    for cfg in configs:
        summary = CellSummary(cell_id=cfg.cell_id, policy=cfg.policy, catalogue=cfg.catalogue.name)

        def record(scene: Scene, cfg: CellConfig = cfg, summary: CellSummary = summary) -> None:
            summary.scenes += 1
            summary.first_ns = summary.first_ns or scene.stamp_ns
            summary.last_ns = scene.stamp_ns
            if scene.outcome is not None:
                summary.outcomes[scene.outcome.code_name] += 1
            if on_scene is not None:
                on_scene(cfg, scene)

        summary.log = write_cell_log(
            PickCell(cfg).run(scenes), out, config=cfg, fmt=fmt, split_size_mb=split_size_mb, on_scene=record
        )
        summaries.append(summary)
    return summaries
