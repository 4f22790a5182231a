"""pickeval: logged deployment data of multi-suction robot pick cells.

The library face, for notebooks and schedulers (the ``pickeval`` command calls the same functions)::

    import pickeval

    configs = pickeval.fleet_configs([pickeval.load_cell_config("item-cell.toml")], cells=2)
    pickeval.simulate(configs, "out/logs", scenes=200)          # synthetic logs (ROS 2 MCAP)
    report = pickeval.ingest(["out/logs"], "out/lake")           # logs -> lake, idempotent
    pickeval.compute_features("out/lake", pickeval.FeatureConfig())
    lake = pickeval.Lake("out/lake")
    picks = lake.table("picks", columns=["pick_id", "label"])    # committed rows, Arrow
    con = pickeval.connect_sql("out/lake")                       # DuckDB, read-only

Names are imported on first use, so ``import pickeval`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from pickeval._version import __version__
from pickeval.errors import (
    ConfigError,
    DecodeError,
    EngineError,
    FormatVersionError,
    LakeError,
    LakeLockedError,
    LogReadError,
    PickevalError,
    SimError,
)

if TYPE_CHECKING:
    from pickeval.engine import Engine, NullProgress, Progress
    from pickeval.features import FeatureConfig, FeatureRunReport, compute_features
    from pickeval.ingest import IngestOptions, IngestReport, TopicMap, ingest, load_topic_map
    from pickeval.lake import Lake
    from pickeval.logs import inspect_logs, open_log
    from pickeval.sim import CellConfig, fleet_configs, load_cell_config, simulate
    from pickeval.sql import connect_sql

_LAZY: dict[str, tuple[str, str]] = {
    "Lake": ("pickeval.lake", "Lake"),
    "simulate": ("pickeval.sim", "simulate"),
    "fleet_configs": ("pickeval.sim", "fleet_configs"),
    "CellConfig": ("pickeval.sim", "CellConfig"),
    "load_cell_config": ("pickeval.sim", "load_cell_config"),
    "ingest": ("pickeval.ingest", "ingest"),
    "IngestOptions": ("pickeval.ingest", "IngestOptions"),
    "IngestReport": ("pickeval.ingest", "IngestReport"),
    "TopicMap": ("pickeval.ingest", "TopicMap"),
    "load_topic_map": ("pickeval.ingest", "load_topic_map"),
    "compute_features": ("pickeval.features", "compute_features"),
    "FeatureConfig": ("pickeval.features", "FeatureConfig"),
    "FeatureRunReport": ("pickeval.features", "FeatureRunReport"),
    "inspect_logs": ("pickeval.logs", "inspect_logs"),
    "open_log": ("pickeval.logs", "open_log"),
    "connect_sql": ("pickeval.sql", "connect_sql"),
    "Engine": ("pickeval.engine", "Engine"),
    "Progress": ("pickeval.engine", "Progress"),
    "NullProgress": ("pickeval.engine", "NullProgress"),
}

__all__ = [
    "CellConfig",
    "ConfigError",
    "DecodeError",
    "Engine",
    "EngineError",
    "FeatureConfig",
    "FeatureRunReport",
    "FormatVersionError",
    "IngestOptions",
    "IngestReport",
    "Lake",
    "LakeError",
    "LakeLockedError",
    "LogReadError",
    "NullProgress",
    "PickevalError",
    "Progress",
    "SimError",
    "TopicMap",
    "__version__",
    "compute_features",
    "connect_sql",
    "fleet_configs",
    "ingest",
    "inspect_logs",
    "load_cell_config",
    "load_topic_map",
    "open_log",
    "simulate",
]


def __getattr__(name: str) -> Any:
    try:
        module, attribute = _LAZY[name]
    except KeyError:
        msg = f"module 'pickeval' has no attribute {name!r}"
        raise AttributeError(msg) from None
    value = getattr(importlib.import_module(module), attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
