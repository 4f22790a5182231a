"""No outcome-revealing column can enter a model: inputs come from an allow-list only."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from pickeval.errors import ConfigError, ModelError
from pickeval.features.registry import FEATURE_NAMES, FEATURE_SET_VERSION, feature_file_name
from pickeval.lake import Lake
from pickeval.models import (
    GROUP_ID_COLUMNS,
    INPUT_ALLOW_LIST,
    OUTCOME_COLUMNS,
    ShallowConfig,
    ShallowModel,
    check_inputs,
    contract,
    feature_matrix,
)
from pickeval.schemas.lake import PICKS, SIM_TRUTH

if TYPE_CHECKING:
    from pathlib import Path

FORBIDDEN = (
    "duration",
    "outcome_stamp",
    "lifted_instance_ids",
    "outcome",
    "outcome_code",
    "label",
    "p_success",
)


def test_every_outcome_revealing_column_is_forbidden() -> None:
    assert set(FORBIDDEN) <= OUTCOME_COLUMNS
    assert set(SIM_TRUTH.names) - {"pick_id", "attempt_id", "cell_id", "date"} <= OUTCOME_COLUMNS
    assert not OUTCOME_COLUMNS & set(INPUT_ALLOW_LIST["features"])
    # Nothing of the picks table but what the features restate is an input.
    assert not set(PICKS.names) & set(INPUT_ALLOW_LIST["features"])
    # The deep model's pick geometry and crops: the candidate as chosen, nothing of what followed.
    for table in ("picks", "crops"):
        assert not OUTCOME_COLUMNS & set(INPUT_ALLOW_LIST[table])
    assert "score" not in INPUT_ALLOW_LIST["picks"]  # the picker's score enters as the feature only


@pytest.mark.parametrize("column", FORBIDDEN)
def test_asking_for_a_revealing_column_is_refused(column: str) -> None:
    with pytest.raises(ModelError, match="reveal the pick's outcome"):
        check_inputs("features", [*FEATURE_NAMES[:3], column])
    with pytest.raises(ConfigError, match="reveal the pick's outcome"):
        ShallowConfig(features=(*FEATURE_NAMES[:3], column))


def test_the_tote_id_never_enters_a_model(monkeypatch: pytest.MonkeyPatch) -> None:
    # An identifier a split groups by: a model reading it would learn the tote, not the pick.
    assert "tote_id" in PICKS.names and "tote_id" in GROUP_ID_COLUMNS
    assert not any(GROUP_ID_COLUMNS & set(columns) for columns in INPUT_ALLOW_LIST.values())
    for table in ("picks", "features"):
        with pytest.raises(ModelError, match="tote_id name a group of picks"):
            check_inputs(table, ["tote_id"])
    with pytest.raises(ConfigError, match="tote_id"):
        ShallowConfig(features=(*FEATURE_NAMES[:3], "tote_id"))
    monkeypatch.setitem(contract.INPUT_ALLOW_LIST, "picks", (*INPUT_ALLOW_LIST["picks"], "tote_id"))
    with pytest.raises(ModelError, match="never a model input"):
        check_inputs("picks", ["pixel_u", "tote_id"])


def test_a_tampered_allow_list_still_refuses_revealing_columns(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(contract.INPUT_ALLOW_LIST, "features", (*FEATURE_NAMES, "duration"))
    with pytest.raises(ModelError, match="duration"):
        check_inputs("features", ["duration"])
    with pytest.raises(ModelError, match="not a model input"):
        check_inputs("scenes", ["fx"])


def test_an_extra_duration_column_in_a_features_file_is_ignored(
    lake_copy: Path, shallow_checkpoint: Path
) -> None:
    lake = Lake(lake_copy)
    ids = lake.table("picks", columns=["pick_id"]).column(0).to_pylist()
    model = ShallowModel.load(shallow_checkpoint)
    _, clean = model.predict(lake, ids)
    # Every features file gains the outcome-revealing column `duration`, filled with the truth.
    picks = lake.table("picks", columns=["pick_id", "duration", "label"])
    truth = dict(zip(picks["pick_id"].to_pylist(), picks["label"].to_pylist(), strict=True))
    for path in lake.files("features"):
        table = pq.read_table(path)
        leak = pa.array([10.0 if truth[p] else -10.0 for p in table["pick_id"].to_pylist()], pa.float32())
        pq.write_table(
            table.append_column("duration", leak).replace_schema_metadata(table.schema.metadata), path
        )
    matrix = feature_matrix(lake, ids)
    assert "duration" not in matrix.names and matrix.names == FEATURE_NAMES
    _, tampered = model.predict(lake, ids)
    np.testing.assert_array_equal(clean, tampered)


def test_files_of_another_feature_set_are_not_read(lake_copy: Path) -> None:
    # A lake keeps the rows of an older feature set beside the current one (models trained on it read
    # them). Such files may lack columns that the current set added; readers of the current set must
    # not open them.
    lake = Lake(lake_copy)
    before = feature_matrix(lake)
    path = lake.files("features")[0]
    table = pq.read_table(path)
    older = table.drop_columns([FEATURE_NAMES[-1]]).set_column(
        table.schema.get_field_index("feature_set_version"),
        "feature_set_version",
        pa.array([FEATURE_SET_VERSION - 1] * table.num_rows, pa.int32()),
    )
    older_name = feature_file_name(path.stem.split("-", 2)[2], version=FEATURE_SET_VERSION - 1)
    pq.write_table(older.replace_schema_metadata(table.schema.metadata), path.with_name(older_name))
    with lake.transaction(app_id="tests older feature set") as tx:
        tx.add("features", [path.with_name(older_name)])
    after = feature_matrix(lake)
    assert after.pick_ids == before.pick_ids
    np.testing.assert_array_equal(after.values, before.values)
    # The older set's own reader reads its file, and only its columns.
    previous = feature_matrix(lake, names=FEATURE_NAMES[:-1], feature_set_version=FEATURE_SET_VERSION - 1)
    assert sorted(previous.pick_ids) == sorted(table.column("pick_id").to_pylist())
