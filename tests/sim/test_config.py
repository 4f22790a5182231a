"""Cell configurations: bundled files load, bad ones fail naming the field."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ConfigError
from pickeval.sim.config import CellConfig, bundled_configs, config_from_dict, load_cell_config

if TYPE_CHECKING:
    from pathlib import Path


@pytest.mark.parametrize("name", ["item-cell.toml", "package-cell.toml"])
def test_bundled_configs_load(name: str) -> None:
    assert name in bundled_configs()
    cfg = load_cell_config(name)
    assert cfg.camera.width == 612 and cfg.camera.height == 512
    assert len(cfg.gripper.cups) >= 6


def test_bundled_config_by_its_bare_name() -> None:
    assert load_cell_config("item-cell") == load_cell_config("item-cell.toml")


def test_bare_name_prefers_a_file_of_that_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "item-cell").write_text("[camera]\nwidth = 0\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="item-cell"):
        load_cell_config("item-cell")


def test_package_cell_has_only_parcels() -> None:
    cfg = load_cell_config("package-cell.toml")
    assert set(cfg.catalogue.mix) == {"box", "envelope", "poly_bag"}
    assert cfg.catalogue.variant == "packages"


def test_unknown_field_is_named(tmp_path: Path) -> None:
    path = tmp_path / "cell.toml"
    path.write_text('cell_id = "x"\n[camera]\nwidht = 612\n')
    with pytest.raises(ConfigError, match=r"cell.toml: unknown field camera\.widht"):
        load_cell_config(path)


def test_negative_size_is_named() -> None:
    with pytest.raises(ConfigError, match=r"tote\.length_m must be a number in \(0, 20\], got -0\.6"):
        config_from_dict({"tote": {"length_m": -0.6}})


def test_empty_catalogue_is_named() -> None:
    with pytest.raises(ConfigError, match=r"catalogue\.mix is empty"):
        config_from_dict({"catalogue": {"mix": {}}})


def test_unknown_class_and_policy_are_named() -> None:
    with pytest.raises(ConfigError, match=r"catalogue\.mix has unknown class 'sofa'"):
        config_from_dict({"catalogue": {"mix": {"sofa": 1.0}}})
    with pytest.raises(ConfigError, match=r"policy must be one of standard, random"):
        config_from_dict({"policy": "greedy"})


def test_wrong_types_are_named() -> None:
    with pytest.raises(ConfigError, match=r"tote\.initial_items must be an integer"):
        config_from_dict({"tote": {"initial_items": 2.5}})
    with pytest.raises(ConfigError, match=r"camera must be a table"):
        config_from_dict({"camera": 3})


def test_tote_must_fit_the_view() -> None:
    with pytest.raises(ConfigError, match="does not fit the camera's view"):
        config_from_dict({"tote": {"length_m": 1.5}})


def test_missing_file_lists_bundled_configs(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"bundled: item-cell\.toml, package-cell\.toml"):
        load_cell_config(tmp_path / "nope.toml")


def test_config_is_frozen() -> None:
    cfg = CellConfig()
    with pytest.raises(AttributeError):
        cfg.seed = 3  # type: ignore[misc]
