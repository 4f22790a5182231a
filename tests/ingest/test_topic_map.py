from __future__ import annotations

from dataclasses import fields
from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ConfigError
from pickeval.ingest.topic_map import (
    ENCODINGS,
    ROLES,
    RoleBinding,
    RoleTables,
    TopicMap,
    default_topic_map,
    load_topic_map,
)

if TYPE_CHECKING:
    from pathlib import Path

FOREIGN = """
name = "cell-b"
cell_id = "cell-b"
association_tolerance_ms = 8
[roles.color]
topic = "/cam/rgb/compressed"
encoding = "jpeg"
[roles.depth]
topic = "/cam/depth"
encoding = "32FC1"
[roles.attempt]
topic = "/pick/attempt"
"""


def test_default_map_binds_every_role_of_the_synthetic_cell() -> None:
    tmap = default_topic_map()
    assert tmap.name == "synthetic-cell"
    assert {b.role for b in tmap.bindings} == set(ROLES)
    assert tmap.binding("color") == RoleBinding("color", "/camera/color/image_raw", "rgb8")
    assert tmap.role_of("/picking/outcome").role == "outcome"  # type: ignore[union-attr]
    assert tmap.role_of("/tf") is None
    assert tmap.association_tolerance_ns == 5_000_000
    assert (tmap.image_width, tmap.image_height) == (612, 512)


def test_a_foreign_map_reads_topics_encodings_and_settings(tmp_path: Path) -> None:
    path = tmp_path / "cell-b.toml"
    path.write_text(FOREIGN)
    tmap = load_topic_map(path)
    assert tmap.cell_id == "cell-b"
    assert tmap.association_tolerance_ns == 8_000_000
    assert tmap.binding("color").msgtype == "sensor_msgs/msg/CompressedImage"  # type: ignore[union-attr]
    assert tmap.binding("depth").encoding == "32FC1"  # type: ignore[union-attr]
    assert tmap.binding("instances") is None
    assert tmap.image_width is None


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("colour_space = 'srgb'\n" + FOREIGN, "unknown field colour_space"),
        (
            FOREIGN + "\n[roles.colour]\ntopic = '/x'\n",
            "unknown field roles.colour (did you mean roles.color?)",
        ),
        (FOREIGN.replace('encoding = "jpeg"', 'encoding = "jpeg"\nquality = 90'), "roles.color.quality"),
        (FOREIGN.replace('"32FC1"', '"32FC3"'), "roles.depth.encoding must be one of 16UC1, 32FC1"),
        (FOREIGN + '\n[roles.outcome]\ntopic = "/pick/attempt"\n', "bound to both 'attempt' and 'outcome'"),
        (
            FOREIGN.replace('topic = "/pick/attempt"', 'topic = "/pick/attempt"\nencoding = "rgb8"'),
            "unknown field roles.attempt.encoding; fields of [roles.attempt]: topic",
        ),
        ("name = 'x'\n", "missing field roles: give a table"),
        ("[roles.color\n", "not valid TOML"),
    ],
)
def test_a_malformed_map_names_the_file_and_the_key(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_topic_map(path)
    assert str(path) in str(info.value)
    assert fragment in str(info.value)


def test_a_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read the topic map"):
        load_topic_map(tmp_path / "absent.toml")


def test_topic_map_is_frozen_and_checks_its_values() -> None:
    color = RoleBinding("color", "/c", "rgb8")
    tmap = TopicMap("t", (color,))
    with pytest.raises(AttributeError):
        tmap.name = "u"  # type: ignore[misc]
    with pytest.raises(ConfigError, match="binds no role"):
        TopicMap("t", ())
    with pytest.raises(ConfigError, match="absolute topic"):
        RoleBinding("color", "camera", "rgb8")
    with pytest.raises(ConfigError, match="positive"):
        TopicMap("t", (color,), image_width=0)
    with pytest.raises(ConfigError, match=">= 0"):
        TopicMap("t", (color,), association_tolerance_ns=-1)


def test_the_file_has_one_table_per_role_and_the_encodings_of_the_contract() -> None:
    assert {f.name for f in fields(RoleTables)} == set(ROLES)
    assert ENCODINGS == {
        "color": ("rgb8", "bgr8", "jpeg", "png"),
        "depth": ("16UC1", "32FC1"),
        "instances": ("16UC1", "32SC1"),
    }


def test_a_binding_refuses_wrong_types_from_python() -> None:
    with pytest.raises(ConfigError, match=r"RoleBinding\.topic must be a string, got 7"):
        RoleBinding("color", 7, "rgb8")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"TopicMap\.image_width must be an integer, got true"):
        TopicMap("t", (RoleBinding("color", "/c", "rgb8"),), image_width=True)
