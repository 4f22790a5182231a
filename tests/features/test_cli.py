"""``pickeval features``: options reach the pipeline, counts are printed, errors exit non-zero."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow.dataset as ds
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE
from pickeval.features import FEATURES_SCHEMA
from pickeval.lake import Lake

from ._scenes import standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_features_command_computes_then_skips(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    result = runner.invoke(app, ["features", "--lake", str(lake), "--crop-size", "96", "--padding", "30"])
    assert result.exit_code == 0, result.output
    assert "features: 7 computed, 0 up to date" in result.output
    assert "missing_depth 1" in result.output
    crops = ds.dataset(lake / "crops", format="parquet", partitioning="hive").to_table()
    assert set(crops["crop_size"].to_pylist()) == {96}
    assert set(crops["padding_px"].to_pylist()) == {30}
    again = runner.invoke(app, ["features", "--lake", str(lake), "--crop-size", "96", "--padding", "30"])
    assert "features: 0 computed, 7 up to date" in again.output
    assert "crops: 0 computed, 7 up to date" in again.output


def test_config_file_and_options(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    config = tmp_path / "features.toml"
    config.write_text("[features]\ncrop_size = 64\ncompute_crops = false\n")
    result = runner.invoke(app, ["features", "--lake", str(lake), "--config", str(config)])
    assert result.exit_code == 0, result.output
    assert "crops: 0 computed" in result.output
    assert not (lake / "crops").exists()


def test_errors_exit_non_zero(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    bad = runner.invoke(app, ["features", "--lake", str(lake), "--crop-size", "3"])
    assert bad.exit_code == EXIT_USAGE
    assert "crop_size" in bad.output
    missing = runner.invoke(app, ["features", "--lake", str(tmp_path / "nowhere")])
    assert missing.exit_code == EXIT_USAGE  # a path that is no lake is bad usage
    assert "no such lake folder" in missing.output
    assert runner.invoke(app, ["features"]).exit_code == EXIT_USAGE


def test_list_prints_the_registry() -> None:
    result = runner.invoke(app, ["features", "--list"])
    assert result.exit_code == 0
    assert "`cup_planarity_max_mm` | mm" in result.output


def test_force_recomputes_every_row_of_the_settings(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    args = ["features", "--lake", str(lake), "--crop-size", "96"]
    assert runner.invoke(app, args).exit_code == 0
    forced = runner.invoke(app, [*args, "--force"])
    assert forced.exit_code == 0, forced.output
    assert "features: 7 computed, 0 up to date" in forced.output
    assert "crops: 7 computed, 0 up to date" in forced.output
    assert "features: 7 stale rows removed" in forced.output
    # the lake's snapshot (the removed rows' file stays on disk for older snapshots until a vacuum)
    assert Lake(lake).table("features", schema=FEATURES_SCHEMA).num_rows == 7
    again = runner.invoke(app, args)
    assert "features: 0 computed, 7 up to date" in again.output
