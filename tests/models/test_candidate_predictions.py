"""The ``candidate_predictions`` table: written for every candidate, read current rows only."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.lake import Lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.models.candidate_store import (
    read_candidate_predictions,
    remove_stale_candidate_predictions,
    write_candidate_scores,
)
from pickeval.models.contract import ModelInfo
from pickeval.schemas.results import CANDIDATE_PREDICTIONS, PREDICTIONS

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
