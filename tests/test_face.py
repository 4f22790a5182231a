"""The library face: every step of the pipeline under its source's name, results as Arrow and polars,
the lake as a polars LazyFrame over committed rows."""

from __future__ import annotations

import importlib
import inspect
import sys
from typing import TYPE_CHECKING

import numpy as np
import polars as pl
import pyarrow as pa
import pytest

import pickeval
from pickeval import errors
from pickeval.lake import Lake
from pickeval.metrics import failure_breakdown
from pickeval.schemas.outcomes import Outcome
from pickeval.schemas.tabular import Tabular
from pickeval.splits import SplitReport, SplitRule, make_split
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate import EvaluationRun

PIPELINE = (
    "simulate",
    "ingest",
    "compute_features",
    "make_split",
    "train_shallow",
    "train_deep",
    "predict",
    "evaluate_models",
    "evaluate_predictions",
    "build_report",
    "write_report",
    "reevaluate",
    "connect_sql",
    "Lake",
    "demo",
)


@pytest.mark.parametrize("name", sorted(set(pickeval.__all__) - {"__version__"}))
def test_every_name_of_the_face_is_its_sources_name(name: str) -> None:
    if name in {"train_deep", "DeepConfig"}:
        pytest.importorskip("torch")
    value = getattr(pickeval, name)
    assert value.__name__ == name  # the same name at the source and on the face
    source = importlib.import_module(value.__module__)
    assert getattr(source, name) is value


def test_a_face_name_that_is_a_subpackage_stays_the_function() -> None:
    """``pickeval.ingest`` and ``pickeval.demo`` are the functions even after their subpackages of the
    same names are imported."""
    import pickeval.demo.run
    import pickeval.ingest.pipeline
    from pickeval.ingest import IngestOptions

    assert callable(pickeval.ingest) and pickeval.ingest.__name__ == "ingest"
    assert IngestOptions.__module__ == "pickeval.ingest.pipeline"
    assert inspect.ismodule(importlib.import_module("pickeval.ingest"))
    assert pickeval.demo is sys.modules["pickeval.demo.run"].demo


def test_the_face_holds_the_whole_pipeline_and_every_error_family() -> None:
    assert set(PIPELINE) <= set(pickeval.__all__)
    families = {
        n for n, v in vars(errors).items() if inspect.isclass(v) and issubclass(v, errors.PickevalError)
    }
    assert families <= set(pickeval.__all__), sorted(families - set(pickeval.__all__))
    assert sorted(pickeval.__all__) == pickeval.__all__
    with pytest.raises(AttributeError, match="no attribute 'run_features'"):
        _ = pickeval.run_features


def test_lake_scan_is_a_lazy_frame_of_the_committed_rows(sim_lake: Path) -> None:
    lake = Lake(sim_lake)
    scanned = lake.scan("picks").select("pick_id", "label", "cell_id").collect()
    arrow = lake.table("picks", columns=["pick_id", "label", "cell_id"])
    assert scanned.height == arrow.num_rows > 0
    assert sorted(scanned["pick_id"].to_list()) == sorted(arrow.column("pick_id").to_pylist())
    by_cell = lake.scan("picks").group_by("cell_id").agg(pl.len()).collect()
    assert by_cell["len"].sum() == arrow.num_rows


def test_lake_scan_ignores_files_the_manifest_does_not_commit(sim_lake: Path, tmp_path: Path) -> None:
    """A killed run's part file (its source not committed) is in the folder but not in the scan."""
    copy = copy_lake(sim_lake, tmp_path / "lake", tables=COPIED)
    lake = Lake(copy)
    before = lake.scan("picks").collect().height
    committed = lake.files("picks")[0]
    stray = committed.with_name("part-0123456789abcdef0123456789abcdef.parquet")
    stray.write_bytes(committed.read_bytes())
    assert lake.scan("picks").collect().height == before


def test_a_table_without_rows_scans_empty_or_says_what_writes_it(sim_lake: Path, tmp_path: Path) -> None:
    lake = Lake(copy_lake(sim_lake, tmp_path / "lake", tables=("picks", "manifest")))
    assert lake.scan("predictions").collect().height == 0
    assert "model_id" in lake.scan("predictions").collect_schema().names()
    with pytest.raises(errors.LakeError, match="pickeval features"):
        lake.scan("features")


def test_results_export_to_arrow_and_polars(sim_lake: Path, tmp_path: Path) -> None:
    lake = copy_lake(sim_lake, tmp_path / "lake", tables=COPIED)
    report = make_split(lake, name="by-scene", rule=SplitRule(strategy="scene"))
    assert isinstance(report, SplitReport) and isinstance(report, Tabular)
    table = report.to_arrow()
    assert isinstance(table, pa.Table)
    assert table.column("role").to_pylist() == ["train", "validation", "test"]
    assert sum(table.column("picks").to_pylist()) == report.added
    frame = report.to_polars()
    assert isinstance(frame, pl.DataFrame) and frame.shape == (3, table.num_columns)


def test_an_evaluation_run_is_its_stored_rows(evaluated_lake: tuple[Path, EvaluationRun]) -> None:
    _, run = evaluated_lake
    frame = run.to_polars()
    assert frame.height == len(run.rows) > 0
    auc = frame.filter((pl.col("metric") == "auc") & (pl.col("slice_column") == ""))
    assert set(auc["model_id"].to_list()) >= {m.model_id for m in run.models}


def test_failure_breakdown_takes_the_outcome_names_of_the_sql_views() -> None:
    names = ["success", "multipick", "success", "mispick", "success", "amnesty", "success", "success"]
    codes = [Outcome[n.upper()].value for n in names]
    score = [0.9, 0.1, 0.8, 0.2, 0.7, 0.3, 0.6, 0.5]
    base = [0.5, 0.6, 0.7, 0.8, 0.9, 0.1, 0.2, 0.3]
    groups = list(range(8))
    by_name = failure_breakdown(
        names, score, base, groups=groups, acceptance=[0.5, 1.0], n_replicates=20, seed=1
    )
    by_code = failure_breakdown(
        codes, score, base, groups=groups, acceptance=[0.5, 1.0], n_replicates=20, seed=1
    )
    np.testing.assert_array_equal(by_name.model_rate.estimate, by_code.model_rate.estimate)
    np.testing.assert_array_equal(by_name.relative_change.low, by_code.relative_change.low)
    with pytest.raises(ValueError, match="unknown names"):
        failure_breakdown(["success", "exploded"], [0.1, 0.2], [0.2, 0.1], groups=[0, 1], n_replicates=5)
