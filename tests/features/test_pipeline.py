"""``compute_features`` on a lake: one row per pick, idempotent, incremental, parallel, atomic."""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pickeval.errors import LakeError
from pickeval.features import decode_crop_row, registry
from pickeval.features.config import FeatureConfig
from pickeval.features.pipeline import compute_features, plan
from pickeval.features.registry import FEATURE_NAMES, FEATURE_SET_VERSION, FEATURE_SET_VERSION_KEY
from pickeval.lake import Lake
from pickeval.lake.layout import LOCK_FILE
from pickeval.lake.transaction import transaction
from pickeval.schemas.images import decode_image

from ._scenes import CELL_ID, DATE, adjacent_boxes, edge_box, flat_box, standard_scenes, write_lake

if TYPE_CHECKING:
    from pathlib import Path

CONFIG = FeatureConfig(crop_size=96)


def _table(lake: Path, name: str) -> pa.Table:
    return Lake(lake).dataset(name).to_table()  # the snapshot: older snapshots' files stay on disk


def _files(lake: Path) -> dict[str, float]:
    """Every file of the lake but its lock file (which records who holds the lock) and its mtime."""
    return {str(p): p.stat().st_mtime_ns for p in lake.rglob("*") if p.is_file() and p.name != LOCK_FILE}


@pytest.fixture
def lake(tmp_path: Path) -> Path:
    return write_lake(tmp_path / "lake", standard_scenes())


def test_one_row_per_pick_with_reasons(lake: Path) -> None:
    report = compute_features(lake, CONFIG)
    picks = _table(lake, "picks")
    features = _table(lake, "features")
    assert sorted(features["pick_id"].to_pylist()) == sorted(picks["pick_id"].to_pylist())
    assert report.result.features == report.result.crops == picks.num_rows == 7
    assert report.result.feature_reasons == {"missing_depth": 1, "empty_segment": 1, "unknown_segment": 1}
    assert set(features["cell_id"].to_pylist()) == {CELL_ID}
    assert set(features["feature_set_version"].to_pylist()) == {FEATURE_SET_VERSION}
    by_pick = {row["pick_id"]: row for row in features.to_pylist()}
    flat = by_pick[flat_box().pick_id(0)]
    assert flat["nan_reason"] is None and flat["cups_on_target"] == 4
    assert all(math.isfinite(flat[name]) for name in FEATURE_NAMES)


def test_crops_table_rows_decode(lake: Path) -> None:
    compute_features(lake, CONFIG)
    crops = _table(lake, "crops")
    assert crops.num_rows == 7
    rows = {r["pick_id"]: r for r in crops.to_pylist()}
    row = rows[flat_box().pick_id(0)]
    assert (row["variant"], row["crop_size"], row["padding_px"]) == ("local", 96, 50)
    assert (row["window_x0"], row["window_y0"], row["window_side"]) == (196, 146, 220)
    for name, shape, dtype in (
        ("rgb", (96, 96, 3), np.uint8),
        ("depth", (96, 96), np.uint16),
        ("semantic", (96, 96), np.uint8),
        ("pick_location", (96, 96), np.uint8),
    ):
        image = decode_image(row[name])
        assert image.shape == shape and image.dtype == dtype, name
    crops_of = decode_crop_row(row)
    assert crops_of is not None and crops_of.window.side == 220
    assert crops_of.depth is not None and crops_of.depth[48, 48] == 900  # the box top under the centre
    assert decode_crop_row(next(r for r in rows.values() if r["crop_reason"] == "empty_segment")) is None
    no_depth = [r for r in rows.values() if r["crop_reason"] == "missing_depth"]
    assert len(no_depth) == 1 and no_depth[0]["depth"] is None and no_depth[0]["rgb"] is not None
    # Small row groups: a loader reads a few crops at a time.
    for path in (lake / "crops").rglob("*.parquet"):
        assert pq.ParquetFile(path).metadata.row_group(0).num_rows <= CONFIG.crop_row_group_rows


def test_second_run_changes_nothing(lake: Path) -> None:
    compute_features(lake, CONFIG)
    before = _files(lake)
    report = compute_features(lake, CONFIG)
    assert (report.result.features, report.result.crops, len(report.result.files)) == (0, 0, 0)
    assert (report.features_up_to_date, report.crops_up_to_date) == (7, 7)
    assert _files(lake) == before


def test_new_picks_only_are_computed(lake: Path) -> None:
    compute_features(lake, CONFIG)
    first = _table(lake, "features")
    write_lake(lake, [flat_box(20), adjacent_boxes(21), edge_box(22)], tag="b")
    report = compute_features(lake, CONFIG)
    assert (report.result.features, report.result.crops) == (3, 3)
    assert report.features_up_to_date == 7
    features = _table(lake, "features")
    assert features.num_rows == 10
    assert len(set(features["pick_id"].to_pylist())) == 10
    # The rows of the first run are untouched.
    old = {r["pick_id"]: r for r in first.to_pylist()}
    now = {r["pick_id"]: r for r in features.to_pylist()}
    for pick_id, row in old.items():
        assert row["cups_on_target"] == now[pick_id]["cups_on_target"] or math.isnan(row["cups_on_target"])


def test_another_crop_size_adds_only_crops(lake: Path) -> None:
    compute_features(lake, CONFIG)
    report = compute_features(lake, replace(CONFIG, crop_size=128, global_view=True))
    assert report.result.features == 0
    assert report.result.crops == 14  # local and global rows at 128
    crops = _table(lake, "crops")
    keys = {(r["variant"], r["crop_size"]) for r in crops.select(["variant", "crop_size"]).to_pylist()}
    assert keys == {("local", 96), ("local", 128), ("global", 128)}


def test_a_new_feature_set_version_recomputes(lake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    compute_features(lake, CONFIG)
    _, tasks = plan(lake, CONFIG)
    assert tasks == []
    # One place holds the version: every module that plans, names or stamps features reads it there.
    monkeypatch.setattr(registry, "FEATURE_SET_VERSION", FEATURE_SET_VERSION + 1)
    _, tasks = plan(lake, CONFIG)
    assert sum(len(t.want_features) for t in tasks) == 7
    assert sum(len(t.want_crops) for t in tasks) == 0
    report = compute_features(lake, CONFIG)
    assert report.result.features == 7
    newer = [
        p
        for p in (lake / "features").rglob("*.parquet")
        if p.name.startswith(f"part-f{FEATURE_SET_VERSION + 1}-")
    ]
    assert len(newer) == 1
    assert pq.read_schema(newer[0]).metadata[FEATURE_SET_VERSION_KEY] == str(FEATURE_SET_VERSION + 1).encode()
    versions = pq.read_table(newer[0], columns=["feature_set_version"])["feature_set_version"].to_pylist()
    assert versions == [FEATURE_SET_VERSION + 1] * 7
    assert plan(lake, CONFIG)[1] == []  # the newer rows count as done


def test_rows_of_the_previous_feature_set_are_recomputed(lake: Path) -> None:
    config = replace(CONFIG, compute_crops=False)
    compute_features(lake, config)
    # The lake as the previous release left it: the same rows stamped with the older version, under
    # its file name, and with that release's occlusion_share (0 on eroded segments).
    old = FEATURE_SET_VERSION - 1
    renamed = {}
    for path in Lake(lake).files("features"):
        table = pq.read_table(path, partitioning=None)
        column = table.schema.get_field_index("feature_set_version")
        table = table.set_column(column, "feature_set_version", pa.array([old] * table.num_rows, pa.int32()))
        column = table.schema.get_field_index("occlusion_share")
        table = table.set_column(column, "occlusion_share", pa.array([0.0] * table.num_rows, pa.float32()))
        meta = {**(table.schema.metadata or {}), FEATURE_SET_VERSION_KEY: str(old).encode()}
        renamed[path] = path.with_name(f"part-f{old}-{path.name.split('-', 2)[2]}")
        pq.write_table(table.replace_schema_metadata(meta), renamed[path])
    with transaction(lake, app_id="tests older release") as tx:
        tx.remove("features", list(renamed))
        tx.add("features", list(renamed.values()))
    _, tasks = plan(lake, config)
    assert sum(len(t.want_features) for t in tasks) == 7
    report = compute_features(lake, config)
    assert report.result.features == 7 and report.features_up_to_date == 0
    features = _table(lake, "features")
    versions = features["feature_set_version"].to_pylist()
    assert sorted(versions) == [old] * 7 + [FEATURE_SET_VERSION] * 7  # the old rows stay beside
    current = [r for r in features.to_pylist() if r["feature_set_version"] == FEATURE_SET_VERSION]
    by_pick = {r["pick_id"]: r for r in current}
    assert by_pick[adjacent_boxes().pick_id(0)]["occlusion_share"] > 0.15  # v2 values, not the stamped 0
    assert plan(lake, config)[1] == []


def test_metadata_records_versions_and_settings(lake: Path) -> None:
    compute_features(lake, CONFIG)
    (path,) = (lake / "features").rglob("*.parquet")
    meta = pq.read_schema(path).metadata
    assert meta[FEATURE_SET_VERSION_KEY] == str(FEATURE_SET_VERSION).encode()
    assert json.loads(meta[b"pickeval.feature_params"])["floor_percentile"] == CONFIG.floor_percentile


def test_two_workers_give_the_same_rows(tmp_path: Path) -> None:
    one = write_lake(tmp_path / "one", standard_scenes())
    two = write_lake(tmp_path / "two", standard_scenes())
    compute_features(one, replace(CONFIG, compute_crops=False))
    report = compute_features(two, replace(CONFIG, compute_crops=False, workers=2, batch_picks=2))
    assert len(report.result.files) > 1  # the work was split into several tasks
    a = _table(one, "features").sort_by("pick_id")
    b = _table(two, "features").sort_by("pick_id")
    for name in ("pick_id", "nan_reason"):
        assert a[name].to_pylist() == b[name].to_pylist()
    for name in FEATURE_NAMES:
        np.testing.assert_array_equal(a[name].to_numpy(), b[name].to_numpy(), err_msg=name)


def test_scene_in_another_date_partition_is_found(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", [flat_box()], date="2026-03-01")
    (old,) = Lake(lake).files("picks")  # the pick's row moves to the next day's partition
    new = lake / "picks" / f"cell_id={CELL_ID}" / "date=2026-03-02" / old.name
    new.parent.mkdir(parents=True)
    shutil.copy(old, new)
    with transaction(lake, app_id="tests another day") as tx:
        tx.remove("picks", [old])
        tx.add("picks", [new])
    compute_features(lake, CONFIG)
    (row,) = _table(lake, "features").to_pylist()
    assert row["date"] == "2026-03-02"
    assert row["nan_reason"] is None


def test_pick_without_scene_is_recorded_not_fatal(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", [flat_box()])
    with transaction(lake, app_id="tests no scene") as tx:
        for table in ("scenes", "scene_images", "segments"):
            tx.remove(table, Lake(lake).files(table))
    report = compute_features(lake, CONFIG)
    assert report.result.feature_reasons == {"missing_scene": 1}
    assert report.result.crop_reasons == {"missing_scene": 1}


def test_failed_write_leaves_no_file(lake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = pq.write_table

    def write_then_fail(table: pa.Table, where: object, **kwargs: object) -> None:
        real(table, where, **kwargs)
        raise OSError("disk full")

    monkeypatch.setattr("pickeval.lake.parquet.pq.write_table", write_then_fail)
    with pytest.raises(LakeError, match=r"cannot be written \(disk full\).*run again"):
        compute_features(lake, replace(CONFIG, compute_crops=False))
    assert not (lake / "features").exists() or not any(p.is_file() for p in (lake / "features").rglob("*"))


def test_lake_without_picks_is_refused(tmp_path: Path) -> None:
    with pytest.raises(LakeError, match="no picks table"):
        compute_features(tmp_path, CONFIG)


def test_partition_columns_come_from_the_path(lake: Path) -> None:
    compute_features(lake, CONFIG)
    files = list((lake / "features").rglob("*.parquet"))
    assert all(p.parent.name == f"date={DATE}" for p in files)
    assert "cell_id" not in pq.read_schema(files[0]).names


def test_only_committed_sources_are_read(tmp_path: Path) -> None:
    lake = write_lake(tmp_path / "lake", standard_scenes(), tag="a")
    write_lake(lake, [flat_box(30), edge_box(31)], tag="b", commit=False)  # an interrupted ingest's
    report = compute_features(lake, CONFIG)
    assert report.picks == 7
    assert _table(lake, "features").num_rows == 7


def test_an_unforeseen_failure_is_recorded_per_pick(lake: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from pickeval.features import expert, tasks

    real = expert.pick_features

    def fails_on_the_flat_box(pick, obs, ctx, config):  # type: ignore[no-untyped-def]
        if pick.pick_id == flat_box().pick_id(0):
            raise ZeroDivisionError
        return real(pick, obs, ctx, config)

    monkeypatch.setattr(tasks, "pick_features", fails_on_the_flat_box)
    report = compute_features(lake, CONFIG)
    assert report.result.features == 7
    assert report.result.feature_reasons["error:ZeroDivisionError"] == 1
    rows = {r["pick_id"]: r for r in _table(lake, "features").to_pylist()}
    assert rows[flat_box().pick_id(0)]["nan_reason"] == "error:ZeroDivisionError"
    assert math.isnan(rows[flat_box().pick_id(0)]["cups_on_target"])


def test_cup_count_of_the_lake_counts_active_cups(tmp_path: Path) -> None:
    # The lake's cup_count is the number of activated cups (1 here), not the gripper's (4).
    spec = edge_box()
    spec.picks[0].cup_mask = 0b0010  # cup 1 only: at x = +2 cm, over the box edge
    lake = write_lake(tmp_path / "lake", [spec])
    assert _table(lake, "picks")["cup_count"].to_pylist() == [1]
    compute_features(lake, replace(CONFIG, compute_crops=False))
    (row,) = _table(lake, "features").to_pylist()
    assert (row["gripper_cups"], row["active_cups"], row["cups_on_target"]) == (4, 1, 0)
