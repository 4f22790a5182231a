"""Issue 20, N7: a source re-ingested with other content under the same pick ids.

The simulator writes one cell's log, which is ingested, featurised and scored; then the same source
path is given a log of another seed 2**31 away (same cell, same attempt ids: the same pick ids, other
picks; `pickeval.sim.cell.first_attempt_id`) and ingested again. Stored predictions are keyed on the
source of the picks row they scored, so the old ones are stale: `predict` re-scores those picks (never
"up to date"), no reader sees the old scores, and a model whose inputs are stale too (features not yet
recomputed) scores nothing until they are.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from typing import TYPE_CHECKING

import pytest

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.models.predict import load_model, predict, scores_of
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import simulate
from pickeval.sql import connect_sql
from tests.models.deep.conftest import CROP_SIZE, crops_lake, tiny_checkpoint  # noqa: F401  (fixtures)

if TYPE_CHECKING:
    from pathlib import Path

SCENES = 12
SEED = 7
OTHER_SEED = SEED + 2**31  # other scenes under the same attempt ids: the seed's high bits are not in them


def _simulate(out: Path, *, seed: int) -> Path:
    """One cell's log of ``SCENES`` scenes under ``out``; the source folder it wrote."""
    simulate([replace(load_cell_config("item-cell.toml"), seed=seed)], out, scenes=SCENES)
    (source,) = (p for p in (out / "item-cell").iterdir() if p.is_dir())
    return source


def _ingest(logs: Path, lake: Path) -> None:
    ingest([logs], lake, options=IngestOptions(workers=1))


def _features(lake: Path, *, crops: bool = False) -> None:
    compute_features(lake, FeatureConfig(compute_crops=crops, crop_size=CROP_SIZE, workers=1))


def _picks(lake: Path) -> dict[str, str]:
    rows = Lake(lake).table("picks", columns=["pick_id", "source_id"])
    return dict(zip(rows.column("pick_id").to_pylist(), rows.column("source_id").to_pylist(), strict=True))


def _sql_rows(lake: Path) -> int:
    """The rows analysts see in the ``pick_predictions`` view."""
    return int(connect_sql(lake).execute("SELECT count(*) FROM pick_predictions").fetchall()[0][0])


def _fresh(lake: Path, model: str | Path, ids: list[str]) -> dict[str, float]:
    scored, values = load_model(model).predict(Lake(lake), ids)
    return dict(zip(scored, values.tolist(), strict=True))


def test_a_reingested_source_is_scored_anew(tmp_path: Path, shallow_checkpoint: Path) -> None:
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    source = _simulate(logs, seed=SEED)
    _ingest(logs, lake)
    _features(lake)
    shallow = load_model(shallow_checkpoint).info.model_id
    for model in ("picker", shallow_checkpoint):
        assert predict(lake, model).written == SCENES
    before = _picks(lake)
    ids = sorted(before)
    old_picker = scores_of(Lake(lake), "picker", ids)
    assert _sql_rows(lake) == 2 * SCENES

    shutil.rmtree(source)
    shutil.copytree(_simulate(tmp_path / "other", seed=OTHER_SEED), source)  # the same path, other bytes
    _ingest(logs, lake)
    after = _picks(lake)
    assert sorted(after) == ids  # the same pick ids ...
    assert all(after[p] != before[p] for p in ids)  # ... from a new source
    assert _sql_rows(lake) == 0  # no stale score for analysts either

    picker = predict(lake, "picker")
    assert (picker.written, picker.up_to_date, picker.rescored) == (SCENES, 0, SCENES)
    assert "re-scored" in picker.lines()[0]
    stored = scores_of(Lake(lake), "picker", ids)
    assert stored == _fresh(lake, "picker", ids)
    assert stored != old_picker  # the new picks are other picks

    # The shallow model's inputs are stale too until `pickeval features` runs: nothing is scored from
    # them, and its old predictions are gone from every reader.
    waiting = predict(lake, shallow_checkpoint)
    assert (waiting.written, waiting.unscored, waiting.rescored) == (0, SCENES, SCENES)
    assert scores_of(Lake(lake), shallow, ids) == {}
    _features(lake)
    redone = predict(lake, shallow_checkpoint)
    assert (redone.written, redone.up_to_date) == (SCENES, 0)
    assert scores_of(Lake(lake), shallow, ids) == _fresh(lake, shallow_checkpoint, ids)

    # The stale rows left the files too: one row per model and pick, each of the pick's new source.
    rows = read_result(Lake(lake), "predictions").to_pylist()
    assert len(rows) == 2 * SCENES == _sql_rows(lake)
    assert all(r["source_id"] == after[r["pick_id"]] for r in rows)
    assert predict(lake, "picker").up_to_date == SCENES


def test_a_deep_model_waits_for_the_new_crops(tmp_path: Path, tiny_checkpoint: Path) -> None:  # noqa: F811
    pytest.importorskip("torch")
    logs, lake = tmp_path / "logs", tmp_path / "lake"
    source = _simulate(logs, seed=SEED)
    _ingest(logs, lake)
    _features(lake, crops=True)
    deep = load_model(tiny_checkpoint).info.model_id
    assert predict(lake, tiny_checkpoint).written == SCENES
    shutil.rmtree(source)
    shutil.copytree(_simulate(tmp_path / "other", seed=OTHER_SEED), source)
    _ingest(logs, lake)
    ids = sorted(_picks(lake))
    # The crops in the lake were cut from the old source: no input for the deep model until recomputed.
    waiting = predict(lake, tiny_checkpoint)
    assert (waiting.written, waiting.unscored, waiting.rescored) == (0, SCENES, SCENES)
    assert scores_of(Lake(lake), deep, ids) == {}
    _features(lake, crops=True)
    assert predict(lake, tiny_checkpoint).written == SCENES
    assert scores_of(Lake(lake), deep, ids) == pytest.approx(_fresh(lake, tiny_checkpoint, ids))
