"""The CLI wires the layers: simulate -> ingest -> sql, with meaningful exit codes."""

from __future__ import annotations

from typing import TYPE_CHECKING

from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_USAGE
from pickeval.lake import Lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_simulate_ingest_and_query(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    result = runner.invoke(
        app,
        [
            "simulate",
            "--config",
            "item-cell.toml",
            "--scenes",
            "3",
            "--out",
            str(logs),
            "--cells",
            "2",
            "--format",
            "ros1",
        ],
    )
    assert result.exit_code == 0, result.output
    assert "item-cell-1" in result.output and "item-cell-2" in result.output
    assert sorted(p.name for p in logs.iterdir()) == ["item-cell-1", "item-cell-2"]
    assert runner.invoke(app, ["ingest", str(logs), "--lake", str(lake), "--workers", "1"]).exit_code == 0
    result = runner.invoke(app, ["sql", "--lake", str(lake), "SELECT 'picks=' || count(*) AS n FROM picks"])
    assert result.exit_code == 0, result.output
    assert "picks=6" in result.output


def test_bad_query_and_bad_config_exit_with_usage(tmp_path: Path) -> None:
    lake = tmp_path / "lake"
    lake.mkdir()
    result = runner.invoke(app, ["sql", "--lake", str(lake), "SELECT nope FROM nowhere"])
    assert result.exit_code == EXIT_USAGE
    result = runner.invoke(
        app, ["simulate", "--config", "missing.toml", "--scenes", "1", "--out", str(tmp_path)]
    )
    assert result.exit_code == EXIT_USAGE
    assert "missing.toml" in result.output
    result = runner.invoke(
        app,
        [
            "simulate",
            "--config",
            "item-cell.toml",
            "--scenes",
            "1",
            "--out",
            str(tmp_path),
            "--format",
            "ros3",
        ],
    )
    assert result.exit_code == EXIT_USAGE


def test_ingest_codec_option_is_recorded_and_checked(tmp_path: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    assert (
        runner.invoke(
            app, ["simulate", "--config", "item-cell.toml", "--scenes", "2", "--out", str(logs)]
        ).exit_code
        == 0
    )
    bad = runner.invoke(app, ["ingest", str(logs), "--lake", str(lake), "--codec", "rgb=lz5"])
    assert bad.exit_code == EXIT_USAGE and "lz5" in bad.output
    assert not lake.exists() or not any(lake.rglob("*.parquet"))
    assert runner.invoke(app, ["ingest", str(logs), "--lake", str(lake), "--codec", "png"]).exit_code == 0
    assert set(Lake(lake).table("scene_images", columns=["codec"])["codec"].to_pylist()) == {"png"}
