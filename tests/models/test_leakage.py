"""Columns that reveal a pick's outcome never reach a model, even when planted in the features table.

The planted columns carry the truth of the simulated lake (``picks.duration``, 1.5 s exactly for every
``no_pick``; ``outcome_stamp``; ``lifted_instance_ids``; every column of ``sim_truth``), plus columns whose
names only say that they leak: a model that read any of them would score differently.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest

from pickeval.errors import ConfigError, ModelError
from pickeval.features.pipeline import PICK_COLUMNS
from pickeval.features.registry import FEATURE_NAMES, FEATURES_FILE_SCHEMA
from pickeval.lake import Lake
from pickeval.models import INPUT_ALLOW_LIST, OUTCOME_COLUMNS, ShallowConfig, ShallowModel, check_inputs
from pickeval.models.checkpoint import METADATA_FILE, CheckpointMeta, read_checkpoint
from pickeval.models.contract import feature_matrix
from pickeval.schemas.lake import PARTITION_COLUMNS, PICKS, SIM_TRUTH
from tests.support.model_lake import FAST

if TYPE_CHECKING:
    from pathlib import Path

SIM_TRUTH_COLUMNS = tuple(
    n for n in SIM_TRUTH.names if n not in {"pick_id", "attempt_id", *PARTITION_COLUMNS}
)
PICKS_REVEALING = ("duration", "outcome_stamp", "lifted_instance_ids", "outcome", "outcome_code", "label")
LEAKY_NAMES = ("sim_truth.p_success", "success_hint")  # say what they are, on no list of known columns


def _plant(lake: Lake) -> list[str]:
    """Every features file gains the revealing columns, filled with the truth of its picks."""
    picks = lake.table("picks", columns=["pick_id", *PICKS_REVEALING])
    truth = lake.table("sim_truth", columns=["pick_id", *SIM_TRUTH_COLUMNS])
    planted: list[str] = []
    for path in lake.files("features"):
        table = pq.read_table(path, partitioning=None)
        ids = table["pick_id"]
        for source, names in ((picks, PICKS_REVEALING), (truth, SIM_TRUTH_COLUMNS)):
            rows = source.take(pc.index_in(ids, source["pick_id"]))
            for name in names:
                table = table.append_column(name, rows[name])
        label = picks.take(pc.index_in(ids, picks["pick_id"]))["label"]
        p_success = truth.take(pc.index_in(ids, truth["pick_id"]))["p_success"]
        table = table.append_column(LEAKY_NAMES[0], p_success)
        table = table.append_column(LEAKY_NAMES[1], pc.cast(label, pa.float32()))
        pq.write_table(table.replace_schema_metadata(FEATURES_FILE_SCHEMA.metadata), path)
        planted = [n for n in table.column_names if n not in FEATURES_FILE_SCHEMA.names]
    return planted


def test_the_allow_list_is_the_declared_expert_features() -> None:
    assert INPUT_ALLOW_LIST["features"] == FEATURE_NAMES
    # Beside them, the deep model's crops and the pick's commanded geometry: nothing revealing.
    assert set(INPUT_ALLOW_LIST) == {"features", "picks", "crops"}
    allowed = {c for columns in INPUT_ALLOW_LIST.values() for c in columns}
    assert not allowed & OUTCOME_COLUMNS
    # The features table declares exactly these as float32 columns, beside its keys.
    floats = [f.name for f in FEATURES_FILE_SCHEMA if pa.types.is_float32(f.type)]
    assert tuple(floats) == FEATURE_NAMES
    revealing = {*PICKS_REVEALING, *SIM_TRUTH_COLUMNS, *LEAKY_NAMES}
    assert not revealing & set(FEATURE_NAMES)
    assert {*PICKS_REVEALING, *SIM_TRUTH_COLUMNS} <= OUTCOME_COLUMNS


def test_the_features_are_computed_from_no_revealing_column() -> None:
    # What the features read of a pick: its pose, cups and score, never its outcome.
    assert not set(PICK_COLUMNS) & OUTCOME_COLUMNS
    assert set(PICK_COLUMNS) <= set(PICKS.names)


@pytest.mark.parametrize("column", [*PICKS_REVEALING, *SIM_TRUTH_COLUMNS, *LEAKY_NAMES])
def test_every_revealing_column_is_refused_as_an_input(column: str) -> None:
    with pytest.raises(ModelError):
        check_inputs("features", [FEATURE_NAMES[0], column])
    with pytest.raises(ConfigError):
        ShallowConfig(features=(FEATURE_NAMES[0], column))
    for table in ("picks", "sim_truth"):
        with pytest.raises(ModelError, match=r"not a model input|not model inputs|reveal the pick.s outcome"):
            check_inputs(table, [column])


def test_planted_columns_change_neither_training_nor_prediction(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    lake = Lake(lake_copy)
    ids = lake.table("picks", columns=["pick_id"]).column(0).to_pylist()
    clean_matrix = feature_matrix(lake, ids)
    clean = ShallowModel.load(shallow_checkpoint)
    clean_ids, clean_scores = clean.predict(lake, ids)

    planted = _plant(lake)
    assert set(planted) == {*PICKS_REVEALING, *SIM_TRUTH_COLUMNS, *LEAKY_NAMES}
    on_disk = set(pq.read_schema(lake.files("features")[0]).names)
    assert set(planted) <= on_disk  # the truth is there for the taking

    matrix = feature_matrix(lake, ids)
    assert matrix.names == FEATURE_NAMES
    np.testing.assert_array_equal(matrix.values, clean_matrix.values)
    # The model trained before the planting scores exactly as before.
    after_ids, after_scores = clean.predict(lake, ids)
    assert after_ids == clean_ids
    np.testing.assert_array_equal(after_scores, clean_scores)
    # A model trained on the planted lake learns from the expert features only: the same model.
    retrained = ShallowModel.fit(lake, split="default", config=FAST)
    assert retrained.meta.extra["features"] == list(FEATURE_NAMES)
    retrained_ids, retrained_scores = retrained.predict(lake, ids)
    assert retrained_ids == clean_ids
    np.testing.assert_array_equal(retrained_scores, clean_scores)
    saved = retrained.save(tmp_path / "retrained")
    assert saved.content_hash == clean.meta.content_hash


def test_a_checkpoint_asking_for_a_revealing_column_is_refused(
    shallow_checkpoint: Path, tmp_path: Path
) -> None:
    import json
    import shutil

    out = tmp_path / "tampered"
    shutil.copytree(shallow_checkpoint, out)
    meta = read_checkpoint(out)
    listed = meta.config_toml.replace('features = ["picker_score",', 'features = ["duration",', 1)
    assert listed != meta.config_toml
    other = CheckpointMeta(**{**meta.__dict__, "config_toml": listed})
    (out / METADATA_FILE).write_text(json.dumps({**other.body(), "content_hash": other.computed_hash()}))
    with pytest.raises(ModelError, match="reveal the pick's outcome"):
        ShallowModel.load(out)
