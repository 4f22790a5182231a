"""Hostile values in config files: each is refused with one line naming the file, the field and what is
allowed, never loaded with a silently changed value and never a traceback."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ConfigError
from pickeval.features.config import load_feature_config
from pickeval.ingest.topic_map import load_topic_map
from pickeval.sim.config import load_cell_config

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

COLOR = '[roles.color]\ntopic = "/camera/color"\nencoding = "rgb8"\n'
DEPTH = '[roles.depth]\ntopic = "/camera/depth"\nencoding = "16UC1"\n'

LOADERS: dict[str, Callable[[Path], object]] = {
    "cell": load_cell_config,
    "features": load_feature_config,
    "topic-map": load_topic_map,
}

# (config, TOML text, field named in the message, allowed values named in the message)
CASES: list[tuple[str, str, str, str]] = [
    # --- the cell ---
    ("cell", "[camera]\nwidth = true\n", "camera.width", "an integer in 16..16384"),
    ("cell", "[camera]\nwidth = 612.5\n", "camera.width", "an integer in 16..16384"),
    ("cell", '[camera]\nwidth = "big"\n', "camera.width", "an integer in 16..16384"),
    ("cell", "[camera]\nwidth = 0\n", "camera.width", "an integer in 16..16384"),
    ("cell", "cell_id = 7\n", "cell_id", "a string"),
    ("cell", "[camera]\nfx = nan\n", "camera.fx", "a number in [1, 100000]"),
    ("cell", "[camera]\nfx = inf\n", "camera.fx", "a number in [1, 100000]"),
    ("cell", "[camera]\nfx = -inf\n", "camera.fx", "a number in [1, 100000]"),
    ("cell", "[camera]\nfx = 1e300\n", "camera.fx", "a number in [1, 100000]"),
    ("cell", f"[camera]\nfx = {10**400}\n", "camera.fx", "a number in [1, 100000]"),
    ("cell", "[tote]\nlength_m = 1e300\n", "tote.length_m", "a number in (0, 20]"),
    ("cell", "[tote]\nlength_m = 0\n", "tote.length_m", "a number in (0, 20]"),
    ("cell", "seed = -1\n", "seed", "an integer in 0..9223372036854775807"),
    ("cell", "seed = 99999999999999999999999\n", "seed", "an integer in 0..9223372036854775807"),
    ("cell", 'policy = "greedy"\n', "policy", "one of standard, random"),
    ("cell", "policy = 1\n", "policy", "one of standard, random"),
    ("cell", '[catalogue]\nvariant = "bulk"\n', "catalogue.variant", "one of retail, packages"),
    ("cell", "[catalogue]\nmix = { box = inf }\n", "catalogue.mix.box", "a number in [0, 1000000]"),
    ("cell", "[catalogue]\nmix = { box = -1 }\n", "catalogue.mix.box", "a number in [0, 1000000]"),
    ("cell", "[gripper]\ncups = [[0.1]]\n", "gripper.cups[0]", "a list of 2 values"),
    ("cell", '[gripper]\ncups = "eight"\n', "gripper.cups", "a list, each a list of 2 values"),
    ("cell", "[gripper]\ncups = [[0.1, 5.0]]\n", "gripper.cups[0][1]", "a number in [-1, 1]"),
    ("cell", "[noise]\nedge_hole_probability = 1.5\n", "noise.edge_hole_probability", "in [0, 1]"),
    ("cell", "[noise]\nerosion_px = 2.0\n", "noise.erosion_px", "an integer in 0..100"),
    ("cell", "[schedule]\nshift_end_hour = 25\n", "schedule.shift_end_hour", "a number in [0, 24]"),
    ("cell", "[schedule]\nstart = 2026-03-02T06:00:00Z\n", "schedule.start", "a string"),
    ("cell", "camera = 3\n", "camera", "a table (fields: width, height"),
    ("cell", "[camera]\nwidht = 612\n", "camera.widht", "did you mean camera.width?"),
    ("cell", "[camra]\nwidth = 612\n", "camra", "did you mean camera?"),
    # --- the feature settings ---
    ("features", "crop_size = 100.5\n", "crop_size", "an integer in 16..2048"),
    ("features", 'crop_size = "big"\n', "crop_size", "an integer in 16..2048"),
    ("features", "crop_size = true\n", "crop_size", "an integer in 16..2048"),
    ("features", "[features]\ncrop_size = 8\n", "features.crop_size", "an integer in 16..2048"),
    ("features", "padding_px = -1\n", "padding_px", "an integer in 0..1000"),
    ("features", "padding_px = 1e300\n", "padding_px", "an integer in 0..1000"),
    ("features", 'codec = "jpeg"\n', "codec", "one of zstd1, lz4, png"),
    ("features", "floor_percentile = nan\n", "floor_percentile", "a number in [50, 100]"),
    ("features", "on_target_min_share = 0.5\n", "on_target_min_share", "a number in (0.5, 1]"),
    ("features", 'compute_crops = "yes"\n', "compute_crops", "true or false"),
    ("features", "workers = 0\n", "workers", "an integer in 1..1024"),
    ("features", "crop_sise = 96\n", "crop_sise", "did you mean crop_size?"),
    # --- the topic map ---
    ("topic-map", "association_tolerance_ms = 1e300\n" + COLOR, "association_tolerance_ms", "[0, 60000]"),
    ("topic-map", "association_tolerance_ms = nan\n" + COLOR, "association_tolerance_ms", "[0, 60000]"),
    ("topic-map", "association_tolerance_ms = -1\n" + COLOR, "association_tolerance_ms", "[0, 60000]"),
    ("topic-map", "association_tolerance_ms = 60001\n" + COLOR, "association_tolerance_ms", "[0, 60000]"),
    ("topic-map", 'association_tolerance_ms = "5"\n' + COLOR, "association_tolerance_ms", "[0, 60000]"),
    ("topic-map", "image_width = true\n" + COLOR, "image_width", "an integer in 1..16384"),
    ("topic-map", "image_width = 612.5\n" + COLOR, "image_width", "an integer in 1..16384"),
    ("topic-map", "image_height = 0\n" + COLOR, "image_height", "an integer in 1..16384"),
    ("topic-map", "cell_id = 7\n" + COLOR, "cell_id", "a string"),
    ("topic-map", "name = true\n" + COLOR, "name", "a string"),
    ("topic-map", DEPTH.replace("16UC1", "32FC3"), "roles.depth.encoding", "one of 16UC1, 32FC1"),
    ("topic-map", COLOR.replace('"rgb8"', "3"), "roles.color.encoding", "one of rgb8, bgr8, jpeg, png"),
    ("topic-map", COLOR.replace('"/camera/color"', "7"), "roles.color.topic", "a string"),
    ("topic-map", '[roles.color]\ntopic = "/c"\n', "roles.color.encoding", "one of rgb8, bgr8, jpeg, png"),
    ("topic-map", "roles = 3\n", "roles", "a table (fields: color, depth"),
]


@pytest.mark.parametrize(("config", "text", "field", "allowed"), CASES)
def test_a_hostile_value_is_refused_naming_file_field_and_allowed(
    tmp_path: Path, config: str, text: str, field: str, allowed: str
) -> None:
    path = tmp_path / f"hostile-{config}.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        LOADERS[config](path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert field in message
    assert allowed in message
    assert "\n" not in message and "Traceback" not in message


@pytest.mark.parametrize("config", sorted(LOADERS))
def test_a_syntax_error_names_the_file_and_the_line(tmp_path: Path, config: str) -> None:
    path = tmp_path / f"broken-{config}.toml"
    path.write_text('name = "x"\n\nvalue = = 3\n')
    with pytest.raises(ConfigError) as info:
        LOADERS[config](path)
    message = str(info.value)
    assert message.startswith(f"{path}: not valid TOML")
    assert "line 3" in message and "\n" not in message


@pytest.mark.parametrize("config", sorted(LOADERS))
def test_a_file_that_is_not_text_is_refused(tmp_path: Path, config: str) -> None:
    path = tmp_path / f"binary-{config}.toml"
    path.write_bytes(b"\xff\xfe\x00name = 1\n")
    with pytest.raises(ConfigError, match="not UTF-8 text"):
        LOADERS[config](path)


@pytest.mark.parametrize(
    ("config", "text", "fragment"),
    [
        ("cell", "[tote]\nlength_m = 1.5\n", "does not fit the camera's view"),
        ("cell", 'cell_id = "a/b"\n', "cell_id must be a non-empty name"),
        ("cell", "[catalogue]\nmix = { sofa = 1.0 }\n", "catalogue.mix has unknown class 'sofa'"),
        ("cell", "[gripper]\ncups = []\n", "gripper.cups must list at least one"),
        ("cell", '[schedule]\nstart = "06:00"\n', "schedule.start must be an ISO date-time"),
        ("cell", "[schedule]\nshift_start_hour = 12.0\n", "shift_start_hour (12.0) must come before"),
        ("features", "crop_size = 16\npick_square_px = 17\n", "must not exceed crop_size = 16"),
        (
            "topic-map",
            COLOR + '[roles.depth]\ntopic = "/camera/color"\nencoding = "16UC1"\n',
            "bound to both",
        ),
        ("topic-map", "[roles]\n", "binds no role"),
    ],
)
def test_cross_field_rules_name_the_file(tmp_path: Path, config: str, text: str, fragment: str) -> None:
    path = tmp_path / f"cross-{config}.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        LOADERS[config](path)
    assert str(info.value).startswith(f"{path}: ")
    assert fragment in str(info.value) and "\n" not in str(info.value)
