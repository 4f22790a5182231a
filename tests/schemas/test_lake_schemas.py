"""Lake schemas: keys, partition columns, format version and its migration message."""

from __future__ import annotations

import pytest

from pickeval.errors import LakeError
from pickeval.schemas.lake import PARTITION_COLUMNS, TABLES, file_schema, pick_key, scene_key
from pickeval.schemas.outcomes import Outcome
from pickeval.schemas.version import (
    FORMAT_VERSION,
    FORMAT_VERSION_KEY,
    FormatVersionError,
    check_format_version,
)


def test_keys_are_stable_and_distinct() -> None:
    assert scene_key("cell-a", 123) == scene_key("cell-a", 123)
    assert scene_key("cell-a", 123) != scene_key("cell-b", 123)
    assert scene_key("cell-a", 123) != scene_key("cell-a", 124)
    assert pick_key("cell-a", 1) != pick_key("cell-a", 2)
    assert len(scene_key("c", 1)) == 16


@pytest.mark.parametrize("table", list(TABLES))
def test_partitioned_tables_carry_partition_columns_and_version(table: str) -> None:
    assert set(PARTITION_COLUMNS) <= set(TABLES[table].names)
    schema = file_schema(table)
    assert not set(PARTITION_COLUMNS) & set(schema.names)
    assert schema.metadata[FORMAT_VERSION_KEY] == str(FORMAT_VERSION).encode()


def test_unknown_table_names_the_known_ones() -> None:
    with pytest.raises(LakeError, match="tables: scenes"):
        file_schema("pics")


def test_version_mismatch_says_how_to_migrate() -> None:
    check_format_version(str(FORMAT_VERSION).encode(), where="x.parquet")
    advice = r"x\.parquet: format_version 99.*pickeval ingest LOGS --lake NEW_LAKE"
    with pytest.raises(FormatVersionError, match=advice):
        check_format_version(99, where="x.parquet")
    with pytest.raises(FormatVersionError, match="not written by pickeval"):
        check_format_version(None, where="x.parquet")


def test_outcome_names_round_trip() -> None:
    for outcome in Outcome:
        assert Outcome.from_name(outcome.code_name) is outcome
    assert not Outcome.SUCCESS.is_failure and Outcome.AMNESTY.is_failure
    with pytest.raises(ValueError, match="known codes: success, no_pick"):
        Outcome.from_name("exploded")
