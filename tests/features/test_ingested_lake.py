"""Features on a lake written by ``pickeval ingest``: one row per pick, idempotent, incremental."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING, Any

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from tests.support import cell_logs

if TYPE_CHECKING:
    from pathlib import Path

CONFIG = FeatureConfig(crop_size=64, padding_px=10)


def _rows(lake: Path, table: str) -> list[dict[str, Any]]:
    # the lake's snapshot: a folder also holds the files older snapshots read, until a vacuum
    rows: list[dict[str, Any]] = Lake(lake).dataset(table).to_table().to_pylist()
    return rows


def test_features_follow_the_ingested_picks(tmp_path: Path) -> None:
    logs = cell_logs
    first = logs.write_cell_log(tmp_path / "logs" / "a.mcap", scenes=4, width=160, height=128)
    lake = tmp_path / "lake"
    options = IngestOptions(topic_map=logs.any_size_map(), workers=1)  # logs of 160 x 128 images
    ingest([first.path], lake, options=options)
    report = compute_features(lake, CONFIG)
    picks = _rows(lake, "picks")
    features = _rows(lake, "features")
    assert len(picks) == 4
    assert sorted(r["pick_id"] for r in features) == sorted(r["pick_id"] for r in picks)
    assert report.result.crops == 4
    # The ingested scenes have every image: nothing is missing.
    assert not {k for k in report.result.feature_reasons if k.startswith(("missing", "bad_image"))}

    # Ingesting the same log again changes nothing, so neither does a second features run.
    ingest([first.path], lake, options=options)
    again = compute_features(lake, CONFIG)
    assert (again.result.features, again.result.crops) == (0, 0)

    second = logs.write_cell_log(
        tmp_path / "logs" / "b.mcap", scenes=3, width=160, height=128, start_ns=logs.START_NS + 10**12
    )
    ingest([second.path], lake, options=options)
    more = compute_features(lake, CONFIG)
    assert (more.result.features, more.result.crops) == (3, 3)
    assert len({r["pick_id"] for r in _rows(lake, "features")}) == len(_rows(lake, "features")) == 7


def test_features_of_a_changed_source_follow_its_new_rows(tmp_path: Path) -> None:
    from pickeval.lake.manifest import SUPERSEDED, Manifest

    logs = cell_logs
    path = tmp_path / "logs" / "a.mcap"
    logs.write_cell_log(path, scenes=4, width=160, height=128)
    lake = tmp_path / "lake"
    options = IngestOptions(topic_map=logs.any_size_map(), workers=1)
    ingest([path], lake, options=options)
    assert compute_features(lake, CONFIG).result.features == 4

    # The same path now holds other bytes: one capture fewer, no noise.
    if path.is_dir():
        shutil.rmtree(path)
    else:
        path.unlink()
    logs.write_cell_log(path, scenes=3, width=160, height=128, noise=False)
    ingest([path], lake, options=options)
    assert [e.status for e in Manifest.load(lake).entries].count(SUPERSEDED) == 1
    report = compute_features(lake, CONFIG)
    assert (report.result.features, report.result.crops) == (3, 3)
    assert report.removed["features"].rows == report.removed["crops"].rows == 4
    picks = {r["pick_id"]: r["source_id"] for r in _rows(lake, "picks")}
    for table in ("features", "crops"):
        rows = {r["pick_id"]: r["source_id"] for r in _rows(lake, table)}
        assert rows == picks, table
