"""The ``candidate_predictions`` table: written for every candidate, read current rows only."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError, ModelError
from pickeval.features.candidates import compute_candidate_features
from pickeval.lake import Lake
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.results import read_result, write_partitioned
from pickeval.models import predict, read_predictions
from pickeval.models.candidate_store import (
    read_candidate_predictions,
    remove_stale_candidate_predictions,
    write_candidate_scores,
)
from pickeval.models.contract import ModelInfo
from pickeval.models.predict_candidates import predict_candidates
from pickeval.schemas.results import CANDIDATE_PREDICTIONS, PREDICTIONS
from pickeval.sql import connect_sql
from tests.support.candidate_lake import CANDIDATE_CONFIG, CANDIDATE_SCENES, build_candidate_lake
from tests.support.model_lake import shared

if TYPE_CHECKING:
    from pathlib import Path

INFO = ModelInfo(model_id="m" * 64, name="toy", kind="shallow", score_kind="probability")


def test_the_schema_is_that_of_predictions_with_the_candidate_in_place_of_the_pick() -> None:
    names = [("candidate_index" if n == "pick_id" else n) for n in PREDICTIONS.names]
    assert CANDIDATE_PREDICTIONS.names == names
    assert CANDIDATE_PREDICTIONS.field("candidate_index").type == pa.int32()


def test_written_scores_read_back_and_a_stale_source_is_never_read(lake_copy: Path) -> None:
    lake = Lake(lake_copy)
    candidates = lake.table("candidates", columns=["scene_id", "candidate_index"])
    scenes = sorted(set(candidates.column("scene_id").to_pylist()))[:3]
    some = candidates.filter(pc.is_in(candidates["scene_id"], pa.array(scenes)))
    scores = np.linspace(0.0, 1.0, some.num_rows)
    with lake.lock("test"):
        assert write_candidate_scores(lake, INFO, some, scores) == some.num_rows
    rows = read_candidate_predictions(lake, model_id=INFO.model_id)
    assert rows.schema.names == CANDIDATE_PREDICTIONS.names
    assert rows.num_rows == some.num_rows
    got = {
        (s, i): v
        for s, i, v in zip(
            *(rows.column(c).to_pylist() for c in ("scene_id", "candidate_index", "score")), strict=True
        )
    }
    want = dict(
        zip(
            zip(some.column("scene_id").to_pylist(), some.column("candidate_index").to_pylist(), strict=True),
            scores.tolist(),
            strict=True,
        )
    )
    assert got == want
    assert read_candidate_predictions(lake, model_id="other").num_rows == 0
    # A row scored from a source the lake no longer holds (its scene was re-ingested with other content).
    stale = rows.slice(0, 1).to_pylist()[0]
    stale |= {"source_id": "0" * 16, "candidate_index": 999}
    with lake.lock("test"):
        write_partitioned(
            lake,
            "candidate_predictions",
            pa.Table.from_pylist([stale]),
            prefix=f"cpred-{INFO.model_id[:16]}",
            key="scene_id",
        )
    assert read_result(lake, "candidate_predictions").num_rows == some.num_rows + 1
    assert read_candidate_predictions(lake, model_id=INFO.model_id).num_rows == some.num_rows
    with lake.lock("test"):
        assert remove_stale_candidate_predictions(lake, INFO.model_id) == 1
    assert read_result(lake, "candidate_predictions").num_rows == some.num_rows


@pytest.fixture
def candidate_lake(tmp_path_factory: pytest.TempPathFactory, tmp_path: Path) -> Path:
    built = shared("candidates", lambda: build_candidate_lake(tmp_path_factory.mktemp("candidates")))
    return shutil.copytree(built, tmp_path / "lake")


def _by_key(rows: pa.Table, column: str = "score") -> dict[tuple[str, int], float]:
    return {
        (s, i): v
        for s, i, v in zip(
            *(rows.column(c).to_pylist() for c in ("scene_id", "candidate_index", column)), strict=True
        )
    }


def _executed(lake: Path, pick_scores: dict[str, float]) -> dict[tuple[str, int], float]:
    """Scores of picks by their executed candidate's key."""
    picks = Lake(lake).table("picks", columns=["pick_id", "scene_id", "candidate_index"]).to_pylist()
    return {
        (p["scene_id"], p["candidate_index"]): pick_scores[p["pick_id"]]
        for p in picks
        if p["pick_id"] in pick_scores
    }


def test_the_picker_scores_every_candidate_with_its_logged_score(candidate_lake: Path) -> None:
    report = predict_candidates(candidate_lake, "picker")
    candidates = Lake(candidate_lake).table("candidates", columns=["scene_id", "candidate_index", "score"])
    assert (report.written, report.up_to_date, report.unscored) == (candidates.num_rows, 0, 0)
    rows = read_candidate_predictions(candidate_lake, model_id="picker")
    assert _by_key(rows) == pytest.approx(_by_key(candidates))
    assert set(rows.column("model_kind").to_pylist()) == {"picker"}
    again = predict_candidates(candidate_lake, "picker")
    assert (again.written, again.up_to_date) == (0, candidates.num_rows)
    # The executed candidate scores as its pick does.
    predict(candidate_lake, "picker")
    picks = read_predictions(candidate_lake, "picker")
    executed = _executed(
        candidate_lake, dict(zip(picks["pick_id"].to_pylist(), picks["score"].to_pylist(), strict=True))
    )
    assert executed and {k: _by_key(rows)[k] for k in executed} == pytest.approx(executed)


def test_shallow_scores_candidates_from_their_features_as_it_scores_picks(
    candidate_lake: Path, shallow_checkpoint: Path
) -> None:
    with pytest.raises(ModelError, match=r"run `pickeval features --lake .* --candidates`"):
        predict_candidates(candidate_lake, shallow_checkpoint)
    compute_candidate_features(candidate_lake, CANDIDATE_CONFIG)
    report = predict_candidates(candidate_lake, shallow_checkpoint)
    n = Lake(candidate_lake).table("candidates", columns=["scene_id"]).num_rows
    assert (report.written, report.unscored) == (n, 0)
    rows = read_candidate_predictions(candidate_lake, model_id=report.model_id)
    scores = rows.column("score").to_numpy()
    assert ((scores >= 0) & (scores <= 1)).all() and np.unique(scores).size > 1
    # The same features through the same allow-list: the executed candidate's score is its pick's.
    picked = predict(candidate_lake, shallow_checkpoint)
    assert picked.written == CANDIDATE_SCENES
    picks = read_predictions(candidate_lake, report.model_id)
    executed = _executed(
        candidate_lake, dict(zip(picks["pick_id"].to_pylist(), picks["score"].to_pylist(), strict=True))
    )
    assert len(executed) == CANDIDATE_SCENES
    assert {k: _by_key(rows)[k] for k in executed} == pytest.approx(executed, abs=1e-6)


def test_a_re_ingested_scene_is_scored_again(candidate_lake: Path) -> None:
    first = predict_candidates(candidate_lake, "picker")
    path = next((candidate_lake / "candidate_predictions").rglob("cpred-*.parquet"))
    rows = pq.read_table(path)
    # Scored from a source the lake no longer holds: what a scene re-ingested with other content leaves.
    old = rows.set_column(
        rows.schema.get_field_index("source_id"), "source_id", pa.array(["f" * 64] * rows.num_rows)
    )
    write_atomic(old, path, WriteLayout())
    assert read_candidate_predictions(candidate_lake, model_id="picker").num_rows == 0
    again = predict_candidates(candidate_lake, "picker")
    assert (again.written, again.rescored, again.up_to_date) == (first.written, first.written, 0)
    assert "re-scored" in again.lines()[0]
    assert read_result(Lake(candidate_lake), "candidate_predictions").num_rows == first.written


def test_the_oracle_scores_candidates_with_the_cells_truth(candidate_lake: Path) -> None:
    lake = Lake(candidate_lake)
    truth = lake.table("candidate_truth", columns=["scene_id", "candidate_index", "p_success"])
    candidates = lake.table("candidates", columns=["scene_id"])
    assert truth.num_rows == candidates.num_rows
    report = predict_candidates(candidate_lake, "oracle")
    assert (report.written, report.unscored) == (truth.num_rows, 0)
    rows = read_candidate_predictions(candidate_lake, model_id="oracle")
    assert _by_key(rows) == pytest.approx(_by_key(truth, "p_success"), abs=1e-6)
    assert set(rows.column("model_kind").to_pylist()) == {"oracle"}


def test_the_oracle_is_refused_in_one_line_where_the_cell_logged_no_truth(candidate_lake: Path) -> None:
    shutil.rmtree(candidate_lake / "candidate_truth")
    with pytest.raises(ModelError, match="no candidate_truth table") as refused:
        predict_candidates(candidate_lake, "oracle")
    assert "\n" not in str(refused.value) and "pickeval simulate --candidate-truth" in str(refused.value)


@dataclass(frozen=True)
class _DeepLike:
    @property
    def info(self) -> ModelInfo:
        return ModelInfo(model_id="d" * 64, name="deep-one", kind="deep", score_kind="probability")


def test_a_deep_model_is_refused_in_one_line_naming_the_way_out(candidate_lake: Path) -> None:
    with pytest.raises(ModelError, match="crops of candidates are not built") as refused:
        predict_candidates(candidate_lake, _DeepLike())  # type: ignore[arg-type]
    assert "\n" not in str(refused.value) and "without --candidates" in str(refused.value)


def test_the_cli_flag(candidate_lake: Path) -> None:
    result = CliRunner().invoke(
        app, ["predict", "--lake", str(candidate_lake), "--model", "picker", "--candidates"]
    )
    assert result.exit_code == 0, result.output
    assert "candidate predictions written" in result.output
    shutil.rmtree(candidate_lake / "candidate_truth")
    refused = CliRunner().invoke(
        app, ["predict", "--lake", str(candidate_lake), "--model", "oracle", "--candidates"]
    )
    assert refused.exit_code == 1 and "no candidate_truth table" in refused.output


def test_the_sql_views_show_current_candidate_rows(candidate_lake: Path) -> None:
    con = connect_sql(candidate_lake)
    assert con.execute("SELECT count(*) FROM candidate_predictions").fetchall() == [(0,)]
    written = predict_candidates(candidate_lake, "picker").written
    compute_candidate_features(candidate_lake, CANDIDATE_CONFIG)
    con = connect_sql(candidate_lake)
    query = "SELECT count(*), count(DISTINCT (scene_id, candidate_index)) FROM candidate_features"
    assert con.execute(query).fetchall() == [(written, written)]
    same = "SELECT count(*) FROM candidate_predictions WHERE model_id = 'picker' AND score = picker_score"
    assert con.execute(same).fetchall() == [(written,)]
    # A re-ingested scene's rows (scored from another source) are not shown.
    path = next((candidate_lake / "candidate_predictions").rglob("cpred-*.parquet"))
    rows = pq.read_table(path)
    old = rows.set_column(
        rows.schema.get_field_index("source_id"), "source_id", pa.array(["f" * 64] * rows.num_rows)
    )
    write_atomic(old, path, WriteLayout())
    shown = connect_sql(candidate_lake).execute("SELECT count(*) FROM candidate_predictions").fetchall()
    assert shown == [(written - rows.num_rows,)]


def test_a_role_without_its_split_is_refused(candidate_lake: Path) -> None:
    with pytest.raises(ConfigError, match="give --split too"):
        predict_candidates(candidate_lake, "picker", role="test")
