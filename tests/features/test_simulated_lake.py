"""Features on a lake of the synthetic cell: simulate -> ingest -> features, twice, then more logs."""

from __future__ import annotations

import subprocess
import sys
from typing import TYPE_CHECKING, Any

import pyarrow.dataset as ds
import pytest

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.logs.reader import find_logs

if TYPE_CHECKING:
    from pathlib import Path

CONFIG = FeatureConfig(crop_size=96)


def _rows(lake: Path, table: str) -> list[dict[str, Any]]:
    dataset = ds.dataset(lake / table, format="parquet", partitioning="hive")
    rows: list[dict[str, Any]] = dataset.to_table(columns=["pick_id"]).to_pylist()
    return rows


@pytest.mark.slow
def test_features_on_the_synthetic_cell_are_idempotent_and_incremental(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    command = [sys.executable, "-m", "pickeval.cli", "simulate", "--config", "item-cell.toml"]
    command += ["--scenes", "12", "--out", str(out), "--format", "ros2-mcap", "--cells", "2"]
    subprocess.run(command, check=True, capture_output=True)
    first, *rest = sorted(find_logs([out]), key=str)
    assert rest, "the simulation wrote one log per cell"
    lake = tmp_path / "lake"
    options = IngestOptions(workers=1)

    ingest([first], lake, options=options)
    report = compute_features(lake, CONFIG)
    picks = _rows(lake, "picks")
    assert picks, "the first cell's log holds executed picks"
    assert report.result.features == report.result.crops == len(picks)
    assert sorted(r["pick_id"] for r in _rows(lake, "features")) == sorted(p["pick_id"] for p in picks)
    # A simulated scene has every image: missing or undecodable inputs would be a contract break.
    assert not {k for k in report.result.feature_reasons if k.startswith(("missing", "bad_image", "error"))}
    files = sorted(p for p in lake.rglob("*.parquet") if "features" in p.parts or "crops" in p.parts)

    again = compute_features(lake, CONFIG)
    assert (again.result.features, again.result.crops) == (0, 0)
    assert sorted(p for p in lake.rglob("*.parquet") if "features" in p.parts or "crops" in p.parts) == files

    ingest(rest, lake, options=options)
    more = compute_features(lake, CONFIG)
    all_picks = _rows(lake, "picks")
    assert more.result.features == more.result.crops == len(all_picks) - len(picks) > 0
    features = _rows(lake, "features")
    assert len(features) == len({r["pick_id"] for r in features}) == len(all_picks)
