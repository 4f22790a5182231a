"""Rows of replaced sources and of vanished picks are removed; ``force`` recomputes the current settings."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import pyarrow.parquet as pq

from pickeval.features.config import FeatureConfig
from pickeval.features.pipeline import compute_features, plan
from pickeval.lake import Lake
from pickeval.lake.manifest import Manifest, ManifestEntry

from ._scenes import DATE, edge_box, features_of, flat_box, standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

    import pyarrow as pa

CONFIG = FeatureConfig(crop_size=96)


def _table(lake: Path, name: str) -> pa.Table:
    return Lake(lake).dataset(name).to_table()  # the snapshot: older snapshots' files stay on disk


def _manifest(lake: Path, **statuses: str) -> None:
    entries = [
        ManifestEntry(source_id=sid, path=f"{sid}.mcap", size=1, reader="mcap", status=status)
        for sid, status in statuses.items()
    ]
    Manifest(entries).save(lake)


def _drop_source(lake: Path, tag: str) -> None:
    """What the ingest does to the part files of a source it replaces: takes them out of the lake."""
    store = Lake(lake)
    with store.transaction(app_id="tests replaced source") as tx:
        for table in ("scenes", "scene_images", "segments", "candidates", "picks"):
            tx.remove(table, [p for p in store.files(table) if p.name == f"part-{tag}.parquet"])


def test_rows_of_a_replaced_source_are_recomputed_and_orphans_removed(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes(), tag="a")
    write_lake(lake, [flat_box(30), flat_box(31)], tag="b")
    _manifest(lake, a="ok", b="ok")
    first = compute_features(lake, CONFIG)
    assert first.result.features == first.result.crops == 9
    assert len(list((lake / "features").rglob("*.parquet"))) == 1  # one batch: rows of both sources

    # The log of source b changed: its new bytes (source c) hold scene 30 with other content and no
    # scene 31. The ingest deleted b's part files and marked b superseded.
    _drop_source(lake, "b")
    write_lake(lake, [edge_box(30)], tag="c")
    _manifest(lake, a="ok", b="superseded", c="ok")
    second = compute_features(lake, CONFIG)
    assert (second.result.features, second.result.crops) == (1, 1)
    for table in ("features", "crops"):
        counts = second.removed[table]
        assert (counts.rows, counts.files_rewritten, counts.files_removed) == (2, 1, 0), table
    assert any("2 stale rows removed" in line for line in second.lines())

    features = _table(lake, "features")
    picks = _table(lake, "picks")
    assert sorted(features["pick_id"].to_pylist()) == sorted(picks["pick_id"].to_pylist())
    assert features.num_rows == 8
    sources = dict(zip(features["pick_id"].to_pylist(), features["source_id"].to_pylist(), strict=True))
    assert sources[edge_box(30).pick_id(0)] == "c"
    assert flat_box(31).pick_id(0) not in sources
    assert {sources[s.pick_id(0)] for s in standard_scenes()} == {"a"}
    # The recomputed row holds the new source's values, not the replaced ones.
    row = next(r for r in features.to_pylist() if r["pick_id"] == edge_box(30).pick_id(0))
    new_area = features_of(edge_box(30)).values["segment_area_px"]
    assert row["segment_area_px"] == new_area != features_of(flat_box(30)).values["segment_area_px"]
    crops = _table(lake, "crops")
    assert sorted(crops["pick_id"].to_pylist()) == sorted(picks["pick_id"].to_pylist())
    # The rewritten file (beside the new one) keeps its settings and its small row groups.
    files = Lake(lake).files("crops")
    assert len(files) == 2
    for path in files:
        assert b"pickeval.crop_params" in (pq.read_schema(path).metadata or {})
        assert pq.ParquetFile(path).metadata.row_group(0).num_rows <= CONFIG.crop_row_group_rows

    third = compute_features(lake, CONFIG)
    assert (third.result.features, third.result.crops) == (0, 0)
    assert all(c.rows == 0 for c in third.removed.values())


def test_a_partition_without_picks_loses_its_rows(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", [flat_box(40)], tag="a", date="2026-01-05")
    write_lake(lake, standard_scenes(), tag="b")
    _manifest(lake, a="ok", b="ok")
    compute_features(lake, CONFIG)
    gone = lake / "features" / "cell_id=cell-test" / "date=2026-01-05"
    assert any(gone.glob("*.parquet"))
    _drop_source(lake, "a")  # source a replaced by nothing the lake keeps
    _manifest(lake, a="superseded", b="ok")
    report = compute_features(lake, CONFIG)
    assert report.removed["features"].files_removed == report.removed["crops"].files_removed == 1
    assert not [p for p in Lake(lake).files("features") if gone in p.parents]
    assert set(_table(lake, "features")["date"].to_pylist()) == {DATE}


def test_rows_without_a_source_column_are_recomputed(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    compute_features(lake, CONFIG)
    (path,) = (lake / "features").rglob("*.parquet")
    legacy = pq.read_table(path)
    pq.write_table(legacy.drop_columns(["source_id"]).replace_schema_metadata(legacy.schema.metadata), path)
    report = compute_features(lake, CONFIG)
    assert report.result.features == 7 and report.result.crops == 0
    assert report.removed["features"].files_removed == 1
    assert _table(lake, "features").num_rows == 7


def test_force_recomputes_the_current_settings_only(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    compute_features(lake, FeatureConfig(crop_size=64))
    compute_features(lake, CONFIG)
    small = sorted((lake / "crops").rglob("part-c1-s64-*.parquet"))
    before = {p: p.stat().st_mtime_ns for p in small}
    _, tasks = plan(lake, CONFIG, force=True)
    assert sum(len(t.want_features) for t in tasks) == sum(len(t.want_crops) for t in tasks) == 7
    forced = compute_features(lake, CONFIG, force=True)
    assert (forced.result.features, forced.result.crops) == (7, 7)
    assert forced.removed["features"].rows == forced.removed["crops"].rows == 7
    features, crops = _table(lake, "features"), _table(lake, "crops")
    assert features.num_rows == len(set(features["pick_id"].to_pylist())) == 7  # replaced, not added
    sizes = crops["crop_size"].to_pylist()
    assert (sizes.count(64), sizes.count(96)) == (7, 7)
    assert {p: p.stat().st_mtime_ns for p in small} == before  # other settings untouched
    again = compute_features(lake, CONFIG)
    assert (again.result.features, again.result.crops) == (0, 0)


def test_force_without_crops_keeps_the_crops(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes())
    compute_features(lake, CONFIG)
    forced = compute_features(lake, replace(CONFIG, compute_crops=False), force=True)
    assert (forced.result.features, forced.result.crops) == (7, 0)
    assert forced.removed["crops"].rows == 0
    assert _table(lake, "crops").num_rows == 7
