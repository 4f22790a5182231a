"""DuckDB views and macros over a lake: joins of picks and features, failure rates."""

from __future__ import annotations

from pathlib import Path

import pytest

from pickeval import sql
from pickeval.errors import LakeError
from pickeval.features import FeatureConfig, compute_features
from pickeval.features.registry import FEATURE_SET_VERSION
from tests.features import _scenes as S


@pytest.fixture
def lake(tmp_path: Path) -> Path:
    scenes = S.standard_scenes()
    scenes[1].picks[0].outcome = 5  # adjacent boxes: a mispick
    scenes[2].picks[0].outcome = 1  # edge box: no pick
    return S.write_lake(tmp_path / "lake", scenes)


def test_views_exist_on_a_lake_without_features(lake: Path) -> None:
    con = sql.connect_sql(lake)
    assert con.execute("SELECT count(*) FROM picks").fetchone() == (7,)
    assert con.execute("SELECT count(*) FROM features").fetchone() == (0,)
    row = con.execute("SELECT count(*), count(cups_on_target) FROM pick_features").fetchone()
    assert row == (7, 0)
    assert con.execute("SELECT target_class, n_picks FROM failure_rate_by_class()").fetchall() == [
        ("unknown", 7)
    ]


def test_pick_features_join_and_failure_rates(lake: Path) -> None:
    compute_features(lake, FeatureConfig(crop_size=96))
    con = sql.connect_sql(lake)
    assert con.execute("SELECT count(*), count(DISTINCT pick_id) FROM pick_features").fetchone() == (7, 7)
    mispick = S.adjacent_boxes().pick_id(0)
    row = con.execute(
        "SELECT outcome_code, cups_on_target, cups_on_neighbour, target_class FROM pick_features "
        "WHERE pick_id = ?",
        [mispick],
    ).fetchone()
    assert row == ("mispick", 2.0, 2.0, "box")
    rates = {r[0]: r[1:] for r in con.execute("SELECT * FROM failure_rate_by_class()").fetchall()}
    # Boxes: flat, adjacent (mispick), edge (no pick), two stacked (one of them class 3), no-depth box.
    picks, failures, rate, low, high = rates["box"]
    assert (picks, failures) == (5, 2)
    assert rate == pytest.approx(0.4)
    assert 0.0 < low < rate < high < 1.0
    assert rates["bottle"][:2] == (1, 0)
    by_cups = {r[0]: r[1:3] for r in con.execute("SELECT * FROM failure_rate_by_cups_on_target()").fetchall()}
    assert by_cups[2.0] == (2, 2)  # both picks with two cups off the target failed
    day = con.execute("SELECT cell_id, n_picks, n_failures FROM failure_rate_by_day()").fetchall()
    assert day == [(S.CELL_ID, 7, 2)]
    shares = con.execute("SELECT sum(share) FROM outcome_mix_by_class() GROUP BY target_class").fetchall()
    assert all(s == pytest.approx(1.0) for (s,) in shares)


def test_pick_crops_and_windows(lake: Path) -> None:
    compute_features(lake, FeatureConfig(crop_size=96))
    con = sql.connect_sql(lake)
    columns = [c[0] for c in con.execute("DESCRIBE crop_windows").fetchall()]
    assert "rgb" not in columns and "window_side" in columns
    assert con.execute("SELECT count(*) FROM pick_crops WHERE variant = 'local'").fetchone() == (7,)


def test_features_view_keeps_the_newest_feature_set(lake: Path) -> None:
    compute_features(lake, FeatureConfig(compute_crops=False))
    con = sql.connect_sql(lake)
    # The same rows once more, as if a newer feature set had been written beside the old one.
    con.execute(
        "CREATE OR REPLACE VIEW features_all AS SELECT * REPLACE (feature_set_version + 1 AS "
        "feature_set_version) FROM _lake_features_all UNION ALL SELECT * FROM _lake_features_all"
    )
    assert con.execute("SELECT count(*), min(feature_set_version) FROM features").fetchone() == (
        7,
        FEATURE_SET_VERSION + 1,
    )


def test_wilson_interval(lake: Path) -> None:
    con = sql.connect_sql(lake)
    low, high = con.execute("SELECT wilson_low(0, 10), wilson_high(0, 10)").fetchone()  # type: ignore[misc]
    assert low == pytest.approx(0.0, abs=1e-12)
    assert high == pytest.approx(0.2775, abs=1e-3)
    assert con.execute("SELECT wilson_low(0, 0)").fetchone() == (None,)


def test_missing_lake_folder_or_not_a_lake(tmp_path: Path) -> None:
    with pytest.raises(LakeError, match="no such lake folder"):
        sql.connect_sql(Path("/nonexistent/lake"))
    with pytest.raises(LakeError, match="not a lake"):
        sql.connect_sql(Path(__file__).parent)  # a folder, but no lake: never an empty answer
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(LakeError, match="not a lake"):
        sql.connect_sql(tmp_path)


def test_joined_views_name_each_column_once(lake: Path) -> None:
    compute_features(lake, FeatureConfig(crop_size=96))
    con = sql.connect_sql(lake)
    for view in ("pick_features", "pick_crops"):
        names = [c[0] for c in con.execute(f"DESCRIBE {view}").fetchall()]
        assert len(names) == len(set(names)), view
        assert not [n for n in names if n.endswith("_1")], view  # DuckDB's rename of a duplicate
    # The source column of the joined view is the pick's; features and crops name the same source.
    sources = con.execute("SELECT DISTINCT source_id FROM pick_features").fetchall()
    assert sources == con.execute("SELECT DISTINCT source_id FROM features").fetchall()
