"""The feature registry and the features table schema agree."""

from __future__ import annotations

from pickeval.features.registry import (
    FEATURE_NAMES,
    FEATURE_SET_VERSION,
    FEATURE_SET_VERSION_KEY,
    FEATURES,
    FEATURES_BY_NAME,
    FEATURES_FILE_SCHEMA,
    feature_table_markdown,
)
from pickeval.schemas.version import FORMAT_VERSION, FORMAT_VERSION_KEY


def test_names_are_unique_and_documented() -> None:
    assert len(set(FEATURE_NAMES)) == len(FEATURE_NAMES)
    for feature in FEATURES:
        assert feature.description and feature.unit, feature.name
    table = feature_table_markdown()
    assert all(f"`{name}`" in table for name in FEATURE_NAMES)


def test_schema_follows_the_registry_and_records_versions() -> None:
    keys = ["pick_id", "scene_id", "source_id", "feature_set_version", "nan_reason"]
    assert FEATURES_FILE_SCHEMA.names == keys + list(FEATURE_NAMES)
    meta = FEATURES_FILE_SCHEMA.metadata
    assert meta[FEATURE_SET_VERSION_KEY] == str(FEATURE_SET_VERSION).encode()
    assert meta[FORMAT_VERSION_KEY] == str(FORMAT_VERSION).encode()


def test_notes_are_listed() -> None:
    table = feature_table_markdown()
    assert table.splitlines()[0] == f"Expert features, feature set v{FEATURE_SET_VERSION}:"
    assert "| feature | unit | kind | group | description | note |" in table
    gripper = next(line for line in table.splitlines() if line.startswith("| `gripper_cups`"))
    assert gripper.endswith(f"| {FEATURES_BY_NAME['gripper_cups'].note} |")
    assert "constant on the bundled cells" in gripper
    # Every row has the same number of cells: a note never breaks the table.
    assert {line.count("|") for line in table.splitlines()[2:]} == {7}
