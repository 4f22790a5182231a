"""pickeval: logged deployment data of multi-suction robot pick cells.

The library face, for notebooks and schedulers (the ``pickeval`` command calls the same functions,
under the same names as at their source)::

    import pickeval

    configs = pickeval.fleet_configs([pickeval.load_cell_config("item-cell.toml")], cells=2)
    pickeval.simulate(configs, "out/logs", scenes=200)            # synthetic logs (ROS 2 MCAP)
    pickeval.ingest(["out/logs"], "out/lake")                      # logs -> lake, idempotent
    pickeval.compute_features("out/lake", pickeval.FeatureConfig())
    pickeval.make_split("out/lake", name="blocks", rule=pickeval.SplitRule(strategy="block"))
    pickeval.train_shallow("out/lake", split="blocks", out="out/models/shallow")
    run = pickeval.evaluate_models("out/lake", ["out/models/shallow", "oracle"])
    run.to_polars()                                                # every metric row, as a table
    pickeval.write_report(pickeval.build_report("out/lake", ["out/models/shallow"]), "out/report.html")
    lake = pickeval.Lake("out/lake")
    lake.scan("picks")                                             # committed rows, polars LazyFrame
    con = pickeval.connect_sql("out/lake")                         # DuckDB, read-only
    pickeval.demo("demo-out").verdict.line()                       # the main job, its verdict in words

Names are imported on first use, so ``import pickeval`` stays cheap (and the deep model's names need
the ``deep`` extra only when used).
"""

from __future__ import annotations

import importlib
import sys
import types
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
    ModelError,
    PickevalError,
    SimError,
)

if TYPE_CHECKING:
    from pickeval.demo import DemoResult, demo
    from pickeval.engine import Engine, NullProgress, Progress
    from pickeval.evaluate import (
        EvaluationOptions,
        EvaluationRun,
        ModelScores,
        TrainTestOverlapError,
        evaluate_models,
        evaluate_predictions,
        stored_scores,
    )
    from pickeval.features import FeatureConfig, FeatureRunReport, compute_features
    from pickeval.ingest import IngestOptions, IngestReport, TopicMap, ingest, load_topic_map
    from pickeval.lake import Lake
    from pickeval.logs import inspect_logs, open_log
    from pickeval.metrics.errors import MetricError
    from pickeval.models import ShallowConfig, predict, train_shallow
    from pickeval.models.deep import DeepConfig, train_deep
    from pickeval.reeval import ReevalResult, reevaluate
    from pickeval.reports import build_report, write_report
    from pickeval.reports.errors import ReportError
    from pickeval.sim import CellConfig, fleet_configs, load_cell_config, simulate
    from pickeval.splits import SplitRule, make_split
    from pickeval.sql import connect_sql

# Where each name of the face lives: the pipeline's order, then the types it takes and returns.
_SOURCES: dict[str, tuple[str, ...]] = {
    "pickeval.sim": ("simulate", "fleet_configs", "load_cell_config", "CellConfig"),
    "pickeval.logs": ("inspect_logs", "open_log"),
    "pickeval.ingest": ("ingest", "IngestOptions", "IngestReport", "TopicMap", "load_topic_map"),
    "pickeval.features": ("compute_features", "FeatureConfig", "FeatureRunReport"),
    "pickeval.lake": ("Lake",),
    "pickeval.splits": ("make_split", "SplitRule"),
    "pickeval.models": ("train_shallow", "predict", "ShallowConfig"),
    "pickeval.models.deep": ("train_deep", "DeepConfig"),
    "pickeval.evaluate": (
        "evaluate_models",
        "evaluate_predictions",
        "stored_scores",
        "EvaluationOptions",
        "EvaluationRun",
        "ModelScores",
        "TrainTestOverlapError",
    ),
    "pickeval.reports": ("build_report", "write_report"),
    "pickeval.reeval": ("reevaluate", "ReevalResult"),
    "pickeval.sql": ("connect_sql",),
    "pickeval.demo": ("demo", "DemoResult"),
    "pickeval.engine": ("Engine", "Progress", "NullProgress"),
    # the error families of the layers above the bottom one, beside the code that raises them
    "pickeval.metrics.errors": ("MetricError",),
    "pickeval.reports.errors": ("ReportError",),
}
_LAZY: dict[str, str] = {name: module for module, names in _SOURCES.items() for name in names}

__all__ = [
    "CellConfig",
    "ConfigError",
    "DecodeError",
    "DeepConfig",
    "DemoResult",
    "Engine",
    "EngineError",
    "EvaluationOptions",
    "EvaluationRun",
    "FeatureConfig",
    "FeatureRunReport",
    "FormatVersionError",
    "IngestOptions",
    "IngestReport",
    "Lake",
    "LakeError",
    "LakeLockedError",
    "LogReadError",
    "MetricError",
    "ModelError",
    "ModelScores",
    "NullProgress",
    "PickevalError",
    "Progress",
    "ReevalResult",
    "ReportError",
    "ShallowConfig",
    "SimError",
    "SplitRule",
    "TopicMap",
    "TrainTestOverlapError",
    "__version__",
    "build_report",
    "compute_features",
    "connect_sql",
    "demo",
    "evaluate_models",
    "evaluate_predictions",
    "fleet_configs",
    "ingest",
    "inspect_logs",
    "load_cell_config",
    "load_topic_map",
    "make_split",
    "open_log",
    "predict",
    "reevaluate",
    "simulate",
    "stored_scores",
    "train_deep",
    "train_shallow",
    "write_report",
]


class _Face(types.ModuleType):
    """The package's module type: a face name that is also a subpackage's name (``ingest``: the
    function and `pickeval.ingest`, the package) stays the function when the subpackage is imported.

    Python binds a subpackage as an attribute of its parent when it is first imported, which would
    turn ``pickeval.ingest(...)`` into a call of a module after any ``import pickeval.ingest.x``.
    The subpackage stays importable (``from pickeval.ingest import ...`` reads ``sys.modules``).
    """

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _LAZY and isinstance(value, types.ModuleType):
            return
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Face


def __getattr__(name: str) -> Any:
    try:
        module = _LAZY[name]
    except KeyError:
        msg = f"module 'pickeval' has no attribute {name!r}"
        raise AttributeError(msg) from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
