"""FeatureConfig: checks on construction and loading from TOML."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, get_args

import pytest

from pickeval.errors import ConfigError
from pickeval.features.config import CropCodec, FeatureConfig, load_feature_config
from pickeval.schemas.images import CODECS

if TYPE_CHECKING:
    from pathlib import Path


def test_defaults() -> None:
    config = FeatureConfig()
    assert (config.crop_size, config.padding_px, config.workers) == (224, 50, 1)


def test_crop_codecs_are_the_image_codecs() -> None:
    assert get_args(CropCodec) == CODECS


@pytest.mark.parametrize(
    ("field", "value"),
    [("crop_size", 8), ("padding_px", -1), ("codec", "jpeg"), ("workers", 0), ("on_target_min_share", 0.3)],
)
def test_bad_values_name_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=f"FeatureConfig.{field}"):
        FeatureConfig(**{field: value})  # type: ignore[arg-type]


def test_replace_is_checked_like_a_file() -> None:
    with pytest.raises(ConfigError, match=r"FeatureConfig\.crop_size must be an integer in 16\.\.2048"):
        replace(FeatureConfig(), crop_size=100.5)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="must not exceed crop_size"):
        replace(FeatureConfig(), crop_size=16, pick_square_px=17)


def test_frozen() -> None:
    config = FeatureConfig()
    with pytest.raises(AttributeError):
        config.crop_size = 96  # type: ignore[misc]


def test_a_file_table_and_overrides(tmp_path: Path) -> None:
    path = tmp_path / "features.toml"
    path.write_text("[features]\ncrop_size = 128\npadding_px = 30\n")
    config = load_feature_config(path, overrides={"workers": 2})
    assert (config.crop_size, config.padding_px, config.workers) == (128, 30, 2)
    path.write_text("crop_size = 96\n")
    assert load_feature_config(path).crop_size == 96


def test_overrides_of_a_base_config_are_checked() -> None:
    base = FeatureConfig(crop_size=96)
    assert load_feature_config(base, overrides={"padding_px": 20}) == replace(base, padding_px=20)
    with pytest.raises(ConfigError, match=r"^command line: padding_px must be an integer in 0\.\.1000"):
        load_feature_config(base, overrides={"padding_px": -3}, overrides_origin="command line")
    assert load_feature_config(None) == FeatureConfig()


def test_file_errors_name_the_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "features.toml"
    path.write_text("[features]\ncrop_sise = 128\n")
    with pytest.raises(ConfigError, match=r"features\.toml: unknown field features\.crop_sise"):
        load_feature_config(path)
    path.write_text("[features]\ncrop_size = 4\n")
    with pytest.raises(ConfigError, match=r"features\.toml: features\.crop_size must be an integer"):
        load_feature_config(path)
    path.write_text("workers = 2\n[features]\ncrop_size = 96\n")
    with pytest.raises(ConfigError, match=r"features\.toml: workers is outside \[features\]"):
        load_feature_config(path)
    path.write_text("crop_size = = 3\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_feature_config(path)
    with pytest.raises(ConfigError, match="not found"):
        load_feature_config(tmp_path / "missing.toml")
