"""The synthetic pick cell: scenes, sensors, the engineered picker, suction physics, a log writer.

`simulate` runs cells (`CellConfig`, e.g. ``load_cell_config("item-cell.toml")``) and writes their
scenes as real ROS 1 / ROS 2 / MCAP logs; it never writes the lake. A picker from outside the cell (a
model: `pickeval.loop`) is a `ScenePolicy` given to `PickCell` or `simulate`.
"""

from __future__ import annotations

from pickeval.sim.cell import PickCell, Scene, scene_view
from pickeval.sim.config import CellConfig, bundled_configs, load_cell_config
from pickeval.sim.fleet import CellSummary, fleet_configs, simulate
from pickeval.sim.logwriter import FORMATS
from pickeval.sim.policy import ScenePolicy, SceneView

__all__ = [
    "FORMATS",
    "CellConfig",
    "CellSummary",
    "PickCell",
    "Scene",
    "ScenePolicy",
    "SceneView",
    "bundled_configs",
    "fleet_configs",
    "load_cell_config",
    "scene_view",
    "simulate",
]
