"""FeatureConfig: checks on construction and loading from TOML."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.features.config import FeatureConfig, FeatureConfigError

if TYPE_CHECKING:
    from pathlib import Path


def test_defaults() -> None:
    config = FeatureConfig()
    assert (config.crop_size, config.padding_px, config.workers) == (224, 50, 1)


@pytest.mark.parametrize(
    ("field", "value"),
    [("crop_size", 8), ("padding_px", -1), ("codec", "jpeg"), ("workers", 0), ("on_target_min_share", 0.3)],
)
def test_bad_values_name_the_field(field: str, value: object) -> None:
    with pytest.raises(FeatureConfigError, match=f"FeatureConfig.{field}"):
        FeatureConfig(**{field: value})  # type: ignore[arg-type]


def test_frozen() -> None:
    config = FeatureConfig()
    with pytest.raises(AttributeError):
        config.crop_size = 96  # type: ignore[misc]


def test_from_toml_table_and_overrides(tmp_path: Path) -> None:
    path = tmp_path / "features.toml"
    path.write_text("[features]\ncrop_size = 128\npadding_px = 30\n")
    config = FeatureConfig.from_toml(path, workers=2)
    assert (config.crop_size, config.padding_px, config.workers) == (128, 30, 2)
    path.write_text("crop_size = 96\n")
    assert FeatureConfig.from_toml(path).crop_size == 96


def test_from_toml_errors_name_the_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "features.toml"
    path.write_text("[features]\ncrop_sise = 128\n")
    with pytest.raises(FeatureConfigError, match=r"features\.toml: unknown feature setting\(s\) crop_sise"):
        FeatureConfig.from_toml(path)
    path.write_text("[features]\ncrop_size = 4\n")
    with pytest.raises(FeatureConfigError, match=r"features\.toml: FeatureConfig\.crop_size"):
        FeatureConfig.from_toml(path)
    path.write_text("crop_size = = 3\n")
    with pytest.raises(FeatureConfigError, match="not valid TOML"):
        FeatureConfig.from_toml(path)
    with pytest.raises(FeatureConfigError, match="not found"):
        FeatureConfig.from_toml(tmp_path / "missing.toml")


def test_with_options_ignores_none() -> None:
    config = FeatureConfig().with_options(crop_size=96, padding_px=None)
    assert (config.crop_size, config.padding_px) == (96, 50)
