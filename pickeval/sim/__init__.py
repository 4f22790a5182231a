"""The synthetic pick cell: scenes, sensors, the engineered picker, suction physics, a log writer.

`simulate` runs cells (`CellConfig`, e.g. ``load_cell_config("item-cell.toml")``) and writes their
scenes as real ROS 1 / ROS 2 / MCAP logs; it never writes the lake.
"""

from __future__ import annotations

from pickeval.sim.cell import PickCell, Scene
from pickeval.sim.config import CellConfig, bundled_configs, load_cell_config
from pickeval.sim.fleet import CellSummary, fleet_configs, simulate
from pickeval.sim.logwriter import FORMATS

__all__ = [
    "FORMATS",
    "CellConfig",
    "CellSummary",
    "PickCell",
    "Scene",
    "bundled_configs",
    "fleet_configs",
    "load_cell_config",
    "simulate",
]
