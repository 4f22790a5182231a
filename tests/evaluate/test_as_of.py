"""Issue 21, time travel: an evaluation records the lake snapshot it read (``lake_version``), the
report names it, and `evaluate --as-of` / `report --as-of` re-read exactly that snapshot after new
logs arrived; rows of an older pickeval read the version as null."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.compute as pc
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError
from pickeval.evaluate import EvaluationOptions, evaluate_models, read_run
from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.layout import Partition
from pickeval.lake.parquet import WriteLayout
from pickeval.lake.results import read_result
from pickeval.lake.transaction import write_new_file
from pickeval.models import load_model
from pickeval.reports import build_report
from pickeval.schemas.results import ALL_CELLS, result_file_schema
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import simulate

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate import EvaluationRun
    from pickeval.reports.content import Report

runner = CliRunner()
OPTIONS = EvaluationOptions(n_replicates=50, seed=3)


def _numbers(run: EvaluationRun) -> dict[tuple[str, ...], tuple[object, ...]]:
    return {
        (r.model_id, r.metric, r.method, r.slice_column, r.slice_value): (r.value, r.low, r.high, r.n)
        for r in run.rows
    }


def _more_logs(lake: Path, tmp_path: Path) -> None:
    """New logs arrive: a third cell's scenes, ingested and featurised (new lake versions)."""
    cell = replace(load_cell_config("item-cell.toml"), cell_id="item-cell-3", seed=77)
    simulate([cell], tmp_path / "more-logs", scenes=30)
    ingest([tmp_path / "more-logs"], lake, options=IngestOptions(workers=1))
    compute_features(lake, FeatureConfig(compute_crops=False, workers=1))


def _picks_line(report: Report) -> str:
    (overview,) = [t for s in report.sections for t in s.tables if t.title == "Lake"]
    return next(value for name, value in overview.rows if name == "picks")


def test_evaluate_as_of_the_recorded_version_gives_the_same_numbers_after_new_logs(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    read_at = Lake(lake_copy).version
    assert read_at is not None
    first = evaluate_models(lake_copy, ["oracle"], options=OPTIONS)
    # The version read before the run's own commits (picker's and oracle's predictions, then its rows).
    assert first.lake_version == read_at and Lake(lake_copy).version == read_at + 3
    stored = read_run(lake_copy, first.run_id)
    assert set(stored.column("lake_version").to_pylist()) == {read_at}
    old_picks = Lake(lake_copy).table("picks", columns=["pick_id"]).num_rows

    _more_logs(lake_copy, tmp_path)
    assert Lake(lake_copy).table("picks", columns=["pick_id"]).num_rows > old_picks

    again = evaluate_models(Lake(lake_copy, as_of=read_at), ["oracle"], options=OPTIONS)
    assert again.run_id == first.run_id and again.lake_version == read_at
    assert _numbers(again) == _numbers(first)
    oracle = first.models[1].model_id
    auc = again.metric(oracle, "auc", method="scene_bootstrap")
    assert (auc.value, auc.low, auc.high) == (
        (m := first.metric(oracle, "auc", method="scene_bootstrap")).value,
        m.low,
        m.high,
    )
    now = Lake(lake_copy).version
    latest = evaluate_models(lake_copy, ["oracle"], options=OPTIONS)
    assert latest.lake_version == now and latest.n > first.n and latest.run_id != first.run_id

    # An evaluation as of an old version stores its rows in the latest lake, recorded at that version;
    # the scores it computed there are not stored: the picks changed since.
    shallow_id = load_model(shallow_checkpoint).info.model_id
    before = Lake(lake_copy).version
    assert before is not None
    old = evaluate_models(Lake(lake_copy, as_of=read_at), [shallow_checkpoint], options=OPTIONS)
    assert old.stored and old.lake_version == read_at
    assert Lake(lake_copy).version == before + 1  # its rows only
    rows = read_run(lake_copy, old.run_id)
    assert set(rows.column("lake_version").to_pylist()) == {read_at}
    predictions = read_result(Lake(lake_copy), "predictions", filter=pc.field("model_id") == shallow_id)
    assert predictions.num_rows == 0
    with pytest.raises(ConfigError, match="no evaluation run"):
        read_run(Lake(lake_copy, as_of=read_at), old.run_id)  # the old snapshot is as it was

    # The report names the version; --as-of reports a run of that version, its data read there.
    newest = build_report(lake_copy, ["oracle"], role="all")
    assert f"Lake version {now}." in newest.subtitle
    assert _picks_line(newest) == str(latest.n)
    then = build_report(lake_copy, ["oracle"], role="all", as_of=read_at)
    assert f"Evaluation run {first.run_id} " in then.subtitle and f"Lake version {read_at}." in then.subtitle
    assert _picks_line(then) == str(old_picks)
    with pytest.raises(ConfigError, match=f"read at lake version {read_at + 1}.*--as-of {read_at + 1}"):
        build_report(lake_copy, ["oracle"], role="all", as_of=read_at + 1)


def test_rows_of_an_older_pickeval_read_the_lake_version_as_null(
    evaluated_lake: tuple[Path, EvaluationRun], shallow_checkpoint: Path, tmp_path: Path
) -> None:
    import shutil

    lake = tmp_path / "lake"
    shutil.copytree(evaluated_lake[0], lake)
    store = Lake(lake)
    run = evaluated_lake[1]
    # A run written by a pickeval before lake_version: the same rows under another id, without it.
    rows = read_run(store, run.run_id).drop_columns(["lake_version", "cell_id", "date"])
    rows = rows.set_column(0, "run_id", pa.array(["0ld" * 4] * rows.num_rows, pa.string()))
    schema = result_file_schema("evaluations")
    old_schema = pa.schema([f for f in schema if f.name != "lake_version"], metadata=schema.metadata)
    day = run.created_at.date().isoformat()
    with store.lock("test"), store.transaction(app_id="test old rows") as tx:
        path = write_new_file(
            lake, "evaluations", Partition(ALL_CELLS, day), "eval-old", rows.cast(old_schema), WriteLayout()
        )
        tx.add("evaluations", [path])
    old = read_run(lake, "0ld" * 4)
    assert old.num_rows == rows.num_rows and old.column("lake_version").null_count == old.num_rows
    assert set(read_run(lake, run.run_id).column("lake_version").to_pylist()) == {run.lake_version}
    report = build_report(lake, [shallow_checkpoint, "oracle"], run_id="0ld" * 4)
    assert "Lake version not recorded (a run of an older pickeval)" in report.subtitle


def test_cli_evaluate_as_of_a_version_the_lake_lacks_is_bad_usage(lake_copy: Path) -> None:
    latest = Lake(lake_copy).version
    base = ["evaluate", "--lake", str(lake_copy), "--models", "oracle", "--split", "default"]
    base += ["--replicates", "20"]
    missing = runner.invoke(app, [*base, "--as-of", "999"])
    assert missing.exit_code == 2, missing.output
    assert f"no snapshot 999; the lake's latest is {latest}" in missing.output
    done = runner.invoke(app, [*base, "--as-of", str(latest), "--json"])
    assert done.exit_code == 0, done.output
    assert f'"lake_version": {latest}' in done.output
    out = lake_copy.parent / "r.md"
    report = runner.invoke(app, ["report", "--lake", str(lake_copy), "--models", "oracle", "--out", str(out)])
    assert report.exit_code == 0, report.output
    assert f"Lake version {latest}." in out.read_text()


def test_a_report_of_a_run_whose_snapshot_was_vacuumed_says_it_shows_the_latest_lake(
    evaluated_lake: tuple[Path, EvaluationRun], shallow_checkpoint: Path, tmp_path: Path
) -> None:
    import shutil

    lake = tmp_path / "lake"
    shutil.copytree(evaluated_lake[0], lake)
    run = evaluated_lake[1]
    assert f"Lake version {run.lake_version}." in build_report(lake, [shallow_checkpoint, "oracle"]).subtitle
    vacuum = ["lake", "vacuum", "--lake", str(lake), "--retain", "0", "--apply"]
    assert runner.invoke(app, vacuum).exit_code == 0
    report = build_report(lake, [shallow_checkpoint, "oracle"])
    assert f"Lake version {run.lake_version} (no longer readable: vacuumed)" in report.subtitle
