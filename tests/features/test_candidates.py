"""``candidate_features``: the expert features of every logged candidate, computed like ``features``."""

from __future__ import annotations

import math
import shutil
from dataclasses import replace
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.features.candidates import (
    CANDIDATE_FEATURES_SCHEMA,
    candidate_features_file_schema,
    compute_candidate_features,
)
from pickeval.features.registry import FEATURE_NAMES, FEATURE_SET_VERSION, FEATURES_SCHEMA
from pickeval.lake import Lake
from pickeval.lake.check import repair_lake
from pickeval.lake.parquet import WriteLayout, write_atomic
from tests.support.candidate_lake import CANDIDATE_CONFIG, CANDIDATE_SCENES, build_candidate_lake
from tests.support.kill_at import run_killed_at
from tests.support.model_lake import shared

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.features.config import FeatureConfig
    from pickeval.features.expert import FeatureRow
    from pickeval.features.scene import Pick, SceneContext, SceneObservation

CONFIG = CANDIDATE_CONFIG


@pytest.fixture
def lake(tmp_path_factory: pytest.TempPathFactory, tmp_path: Path) -> Path:
    built = shared("candidates", lambda: build_candidate_lake(tmp_path_factory.mktemp("candidates")))
    return shutil.copytree(built, tmp_path / "lake")


def _rows(lake: Path) -> pa.Table:
    return Lake(lake).table("candidate_features", schema=CANDIDATE_FEATURES_SCHEMA)


def _files(lake: Path) -> dict[str, int]:
    return {str(p): p.stat().st_mtime_ns for p in (lake / "candidate_features").rglob("*.parquet")}


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_every_candidate_once_and_the_executed_one_as_its_pick(lake: Path) -> None:
    report = compute_candidate_features(lake, CONFIG)
    candidates = Lake(lake).table("candidates", columns=["scene_id", "candidate_index"])
    rows = _rows(lake)
    assert report.result.rows == rows.num_rows == candidates.num_rows > CANDIDATE_SCENES * 5
    keys = set(zip(rows["scene_id"].to_pylist(), rows["candidate_index"].to_pylist(), strict=True))
    assert len(keys) == rows.num_rows
    assert keys == set(
        zip(candidates["scene_id"].to_pylist(), candidates["candidate_index"].to_pylist(), strict=True)
    )
    assert rows.schema.names[:2] == ["scene_id", "candidate_index"]
    assert set(FEATURE_NAMES) <= set(rows.schema.names)
    # The executed candidate gets exactly the features of its pick: one code path for both.
    picks = Lake(lake).table("picks", columns=["pick_id", "scene_id", "candidate_index"])
    features = Lake(lake).table("features", schema=FEATURES_SCHEMA)
    by_pick = {r["pick_id"]: r for r in features.to_pylist()}
    by_key = {(r["scene_id"], r["candidate_index"]): r for r in rows.to_pylist()}
    compared = 0
    for pick in picks.to_pylist():
        candidate = by_key[(pick["scene_id"], pick["candidate_index"])]
        expected = by_pick[pick["pick_id"]]
        differ = [n for n in (*FEATURE_NAMES, "nan_reason") if not _same(candidate[n], expected[n])]
        assert differ == [], pick["pick_id"]
        compared += 1
    assert compared == picks.num_rows == CANDIDATE_SCENES
    # Other candidates of a scene differ from the executed one (not one row copied twenty times).
    assert len(set(rows["centroid_distance_px"].to_pylist())) > 20


def test_a_rerun_is_a_no_op_and_a_lost_file_is_recomputed_alone(lake: Path) -> None:
    first = compute_candidate_features(lake, CONFIG)
    assert len(first.result.files) >= 3  # four scenes a task
    files = _files(lake)
    again = compute_candidate_features(lake, CONFIG)
    assert (again.result.rows, again.up_to_date) == (0, first.result.rows)
    assert _files(lake) == files
    lost = first.result.files[0]
    n = pq.read_metadata(lost).num_rows
    lost.unlink()  # named by `lake check`, taken out of the lake by `lake repair`
    assert [d.path for d in repair_lake(lake).damaged] == [lost.relative_to(lake)]
    third = compute_candidate_features(lake, CONFIG)
    assert (third.result.rows, third.up_to_date) == (n, first.result.rows - n)
    assert _rows(lake).num_rows == first.result.rows


def test_stale_and_duplicate_rows_are_removed_and_recomputed(lake: Path) -> None:
    first = compute_candidate_features(lake, CONFIG)
    path = first.result.files[0]
    table = pq.read_table(path)
    n = table.num_rows
    # Rows computed from a source the lake no longer holds (the scene re-ingested with other bytes).
    stale = table.set_column(
        table.schema.get_field_index("source_id"), "source_id", pa.array(["f" * 64] * n, pa.string())
    )
    write_atomic(stale.cast(candidate_features_file_schema()), path, WriteLayout())
    # A second copy of another file: what two runs computing the same scenes leave.
    other = first.result.files[1]
    copied = pq.read_metadata(other).num_rows
    copy = other.with_name(f"part-cf{FEATURE_SET_VERSION}-{'0' * 16}.parquet")
    shutil.copy(other, copy)
    with Lake(lake).transaction(app_id="tests two runs") as tx:  # a lake put together from two runs
        tx.add("candidate_features", [copy])
    assert _rows(lake).num_rows == first.result.rows + copied
    again = compute_candidate_features(lake, CONFIG)
    assert again.result.rows == n
    assert again.removed.rows == n + copied
    rows_now = _rows(lake)
    keys = list(zip(rows_now["scene_id"].to_pylist(), rows_now["candidate_index"].to_pylist(), strict=True))
    assert len(keys) == len(set(keys)) == first.result.rows
    assert "f" * 64 not in rows_now["source_id"].to_pylist()


def test_force_recomputes_every_row(lake: Path) -> None:
    first = compute_candidate_features(lake, CONFIG)
    forced = compute_candidate_features(lake, CONFIG, force=True)
    assert forced.result.rows == forced.removed.rows == first.result.rows
    assert _rows(lake).num_rows == first.result.rows


def test_the_cli_flag(lake: Path) -> None:
    result = CliRunner().invoke(app, ["features", "--lake", str(lake), "--no-crops", "--candidates"])
    assert result.exit_code == 0, result.output
    assert "candidate features: " in result.output and "computed" in result.output
    scenes = pc.unique(_rows(lake)["scene_id"])
    assert len(scenes) == CANDIDATE_SCENES


def test_two_workers_compute_what_one_does(lake: Path, tmp_path: Path) -> None:
    other = shutil.copytree(lake, tmp_path / "other")
    compute_candidate_features(lake, CONFIG)
    compute_candidate_features(other, replace(CONFIG, workers=2))
    order = [("scene_id", "ascending"), ("candidate_index", "ascending")]
    one, two = (_rows(p).drop_columns(["cell_id", "date"]).sort_by(order) for p in (lake, other))
    assert one.num_rows == two.num_rows > 0
    assert one.equals(two)


def test_a_candidate_that_breaks_its_scenes_batch_fails_alone(
    lake: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pickeval.features import candidates, expert, tasks

    clean = shutil.copytree(lake, tmp_path / "clean")
    compute_candidate_features(clean, CONFIG)
    bad = _rows(clean).sort_by([("scene_id", "ascending"), ("candidate_index", "ascending")]).slice(3, 1)
    bad_id = f"{bad['scene_id'][0].as_py()}#{bad['candidate_index'][0].as_py()}"
    real = expert.scene_features

    def breaks_on_one(
        picks: Sequence[Pick], obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
    ) -> list[FeatureRow]:
        if any(p.pick_id == bad_id for p in picks):
            raise ZeroDivisionError
        return real(picks, obs, ctx, config)

    def pick_alone(
        pick: Pick, obs: SceneObservation | None, ctx: SceneContext | None, config: FeatureConfig
    ) -> FeatureRow:
        return breaks_on_one([pick], obs, ctx, config)[0]

    # The batch of its scene and the candidate alone (the pick-by-pick retry) both fail on it.
    monkeypatch.setattr(candidates, "scene_features", breaks_on_one)
    monkeypatch.setattr(tasks, "pick_features", pick_alone)
    report = compute_candidate_features(lake, CONFIG)
    assert report.result.reasons["error:ZeroDivisionError"] == 1
    order = [("scene_id", "ascending"), ("candidate_index", "ascending")]
    got, want = (_rows(p).drop_columns(["cell_id", "date"]).sort_by(order).to_pylist() for p in (lake, clean))
    differ = [
        (g["scene_id"], g["candidate_index"])
        for g, w in zip(got, want, strict=True)
        if not all(_same(g[name], w[name]) for name in g)
    ]
    key = (bad["scene_id"][0].as_py(), bad["candidate_index"][0].as_py())
    assert differ == [key]  # its scene's other candidates keep their features
    (row,) = [g for g in got if (g["scene_id"], g["candidate_index"]) == key]
    assert row["nan_reason"] == "error:ZeroDivisionError" and math.isnan(row["cups_on_target"])


@pytest.mark.slow
@pytest.mark.parametrize("step", ["candidate-features-renaming", "first-candidate-features-file"])
def test_a_killed_run_is_completed_by_a_rerun_without_duplicate_keys(
    lake: Path, tmp_path: Path, step: str
) -> None:
    never_killed = shutil.copytree(lake, tmp_path / "never-killed")
    compute_candidate_features(never_killed, CONFIG)
    settings = tmp_path / "features.toml"
    settings.write_text(f"[features]\nbatch_picks = {CONFIG.batch_picks}\ncompute_crops = false\n")
    run_killed_at(step, ["features", "--lake", str(lake), "--config", str(settings), "--candidates"])
    left = _rows(lake).num_rows  # readable, and none: a file in place waits for the driver's commit
    assert left == 0
    report = compute_candidate_features(lake, CONFIG)
    order = [("scene_id", "ascending"), ("candidate_index", "ascending")]
    want, got = (_rows(p).sort_by(order) for p in (never_killed, lake))
    assert report.result.rows == want.num_rows - left  # only what the killed run did not commit
    assert got.equals(want)  # one row per candidate, none twice, the same values
