"""pickeval.config: the strict loader, the TOML writer and round trips of every config pickeval ships."""

from __future__ import annotations

import enum
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Annotated, Literal

import pytest

from pickeval.config import Range, check_fields, dumps_toml, load_config, loads_config, to_dict
from pickeval.errors import ConfigError
from pickeval.features.config import FeatureConfig, load_feature_config
from pickeval.ingest.topic_map import (
    TopicMapFile,
    default_topic_map,
    dumps_topic_map,
    load_topic_map,
)
from pickeval.sim.config import CellConfig, bundled_configs, load_cell_config

PACKAGE = Path(__file__).resolve().parents[1] / "pickeval"


class Colour(enum.StrEnum):
    RED = "red"
    GREEN = "green"


@dataclass(frozen=True)
class Inner:
    level: Annotated[int, Range(0, 10)] = 1
    ratio: float = 0.5

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Sample:
    name: str
    size: Annotated[int, Range(1, 4096)] = 10
    scale: Annotated[float, Range(0, 100, min_open=True)] = 1.0
    flag: bool = False
    out: Path = Path("out")
    mode: Literal["fast", "slow"] = "fast"
    colour: Colour = Colour.RED
    limit: int | None = None
    tags: tuple[str, ...] = ()
    pairs: tuple[tuple[float, float], ...] = ()
    sizes: list[int] = field(default_factory=list)
    weights: dict[str, float] = field(default_factory=dict)
    inner: Inner = field(default_factory=Inner)
    extra: Inner | None = None

    def __post_init__(self) -> None:
        check_fields(self)
        if self.mode == "slow" and self.size > 100:
            msg = f"Sample.size = {self.size} must be <= 100 in slow mode"
            raise ConfigError(msg)


FULL = Sample(
    name='quo"te \\ new\nline tab\t ü \x01 \x7f',
    size=4096,
    scale=1e-300,
    flag=True,
    out=Path("a/b c"),
    mode="fast",
    colour=Colour.GREEN,
    limit=2**62,
    tags=("x", ""),
    pairs=((0.1, -0.2), (3.0, 4.5)),
    sizes=[1, 2],
    weights={"a b": 1.0, "ü": 2.5, "plain_key-1": 0.0},
    inner=Inner(level=10, ratio=-0.25),
    extra=Inner(level=0),
)


def _load(tmp_path: Path, text: str, cls: type = Sample) -> object:
    path = tmp_path / "sample.toml"
    path.write_text(text)
    return load_config(cls, path)


# --- round trips ------------------------------------------------------------------------------------


@pytest.mark.parametrize("config", [Sample(name="x"), FULL], ids=["defaults", "every-type"])
def test_dumps_then_load_gives_the_same_config(config: Sample) -> None:
    text = dumps_toml(config, comment="written by a test\nsecond line")
    assert text.startswith("# written by a test\n# second line\n")
    assert loads_config(Sample, text) == config


def test_to_dict_holds_plain_toml_values() -> None:
    data = to_dict(FULL)
    assert data["colour"] == "green" and data["out"] == "a/b c"
    assert data["pairs"] == [[0.1, -0.2], [3.0, 4.5]]
    assert data["inner"] == {"level": 10, "ratio": -0.25}
    assert load_config(Sample, data) == FULL


@pytest.mark.parametrize("name", ["item-cell.toml", "package-cell.toml"])
def test_shipped_cell_configs_round_trip(name: str) -> None:
    config = load_cell_config(name)
    assert loads_config(CellConfig, dumps_toml(config)) == config


def test_every_shipped_cell_config_is_tested() -> None:
    assert bundled_configs() == sorted(p.name for p in (PACKAGE / "sim" / "configs").glob("*.toml"))


def test_default_configs_round_trip() -> None:
    for config in (CellConfig(), FeatureConfig(), FeatureConfig(crop_size=96, codec="png", workers=4)):
        assert loads_config(type(config), dumps_toml(config)) == config


@pytest.mark.parametrize("path", sorted((PACKAGE / "ingest" / "topic_maps").glob("*.toml")), ids=str)
def test_shipped_topic_maps_round_trip(path: Path, tmp_path: Path) -> None:
    tmap = load_topic_map(path)
    copy = tmp_path / path.name
    copy.write_text(dumps_topic_map(tmap))
    assert load_topic_map(copy) == tmap
    assert loads_config(TopicMapFile, dumps_toml(TopicMapFile.from_topic_map(tmap))).to_topic_map(
        default_name="unused"
    ) == replace(tmap)


def test_the_default_topic_map_round_trips(tmp_path: Path) -> None:
    copy = tmp_path / "copy.toml"
    copy.write_text(dumps_topic_map(default_topic_map()))
    assert load_topic_map(copy) == default_topic_map()


# --- types ------------------------------------------------------------------------------------------


def test_an_int_is_accepted_for_a_float_and_stored_as_one(tmp_path: Path) -> None:
    config = _load(tmp_path, 'name = "x"\nscale = 3\n')
    assert isinstance(config, Sample) and type(config.scale) is float
    assert type(Sample(name="x", scale=3).scale) is float  # direct construction normalises alike


@pytest.mark.parametrize(
    ("line", "fragment"),
    [
        ("size = true", "sample.toml: size must be an integer in 1..4096, got true"),
        ("size = 12.5", "size must be an integer in 1..4096, got 12.5"),
        ('size = "big"', 'size must be an integer in 1..4096, got "big"'),
        ("size = 0", "size must be an integer in 1..4096, got 0"),
        ("scale = 0", "scale must be a number in (0, 100], got 0"),
        ("scale = nan", "scale must be a number in (0, 100], got nan"),
        ("flag = 1", "flag must be true or false, got 1"),
        ("out = 3", "out must be a path (string), got 3"),
        ('mode = "medium"', 'mode must be one of fast, slow, got "medium"'),
        ('colour = "blue"', 'colour must be one of red, green, got "blue"'),
        ("limit = 1.0", "limit must be an integer, got 1.0"),
        ('tags = ["a", 2]', "tags[1] must be a string, got 2"),
        ("pairs = [[1.0]]", "pairs[0] must be a list of 2 values (a number (finite); a number (finite))"),
        ("sizes = 3", "sizes must be a list, each an integer, got 3"),
        ("weights = { a = true }", "weights.a must be a number (finite), got true"),
        ("inner = 3", "inner must be a table (fields: level, ratio), got 3"),
        ("[inner]\nlevel = 11", "inner.level must be an integer in 0..10, got 11"),
        ("[extra]\nratio = inf", "extra.ratio must be a number (finite), got inf"),
        ("[inner]\nlevle = 1", "unknown field inner.levle (did you mean inner.level?); fields of [inner]:"),
        ("nmae = 'y'", "unknown field nmae (did you mean name?); fields of the top level: name, size,"),
        ('mode = "slow"\nsize = 200', "sample.toml: Sample.size = 200 must be <= 100 in slow mode"),
    ],
)
def test_bad_values_are_refused_with_file_field_value_and_allowed(
    tmp_path: Path, line: str, fragment: str
) -> None:
    text = f'name = "x"\n{line}\n' if not line.startswith("nmae") else f"{line}\n"
    with pytest.raises(ConfigError) as info:
        _load(tmp_path, text)
    assert fragment in str(info.value)
    assert "\n" not in str(info.value)


def test_a_missing_required_field_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"sample\.toml: missing field name: give a string$"):
        _load(tmp_path, "size = 3\n")


def test_a_syntax_error_names_the_file_and_the_line(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"sample\.toml: not valid TOML: .*line 2"):
        _load(tmp_path, 'name = "x"\nsize = = 3\n')


def test_a_missing_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"absent\.toml: cannot read the config file: file not found"):
        load_config(Sample, tmp_path / "absent.toml")


def test_unsupported_field_types_are_a_programming_error() -> None:
    @dataclass(frozen=True)
    class Odd:
        value: int | str = 1

    with pytest.raises(TypeError, match=r"only 'X \| None' unions"):
        load_config(Odd, {"value": 1})
    with pytest.raises(TypeError, match="needs a dataclass"):
        load_config(dict, {})


# --- direct construction and overrides --------------------------------------------------------------


def test_direct_construction_and_replace_are_checked() -> None:
    with pytest.raises(ConfigError, match=r"^Sample\.size must be an integer in 1\.\.4096, got true$"):
        Sample(name="x", size=True)
    with pytest.raises(ConfigError, match=r"^Sample\.inner must be an instance of Inner, got a table$"):
        Sample(name="x", inner={"level": 1})  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"Inner\.level must be an integer in 0\.\.10, got -1"):
        replace(Inner(), level=-1)
    assert Sample(name="x", tags=["a"]).tags == ("a",)  # type: ignore[arg-type]


def test_overrides_are_checked_and_name_their_origin() -> None:
    data = {"name": "x", "inner": {"level": 2}}
    config = load_config(Sample, data, overrides={"inner.ratio": 2, "size": 7})
    assert (config.size, config.inner.level, config.inner.ratio) == (7, 2, 2.0)
    assert data == {"name": "x", "inner": {"level": 2}}  # the caller's data is left as it was
    with pytest.raises(ConfigError, match=r"^command line: inner\.level must be an integer in 0\.\.10"):
        load_config(Sample, data, overrides={"inner.level": 99}, overrides_origin="command line")
    with pytest.raises(ConfigError, match=r"^<mapping> with overrides: Sample\.size = 200 must be <= 100"):
        load_config(Sample, data, overrides={"mode": "slow", "size": 200})
    with pytest.raises(ConfigError, match=r"^overrides: unknown field sise \(did you mean size\?\)"):
        load_config(Sample, data, overrides={"sise": 3})


def test_an_instance_with_overrides_is_a_checked_replace() -> None:
    assert load_config(Sample, FULL, overrides={"size": 5}) == replace(FULL, size=5)
    assert load_config(Sample, FULL) == FULL
    with pytest.raises(ConfigError, match=r"^overrides: size must be an integer in 1\.\.4096, got 5\.5$"):
        load_config(Sample, FULL, overrides={"size": 5.5})


def test_fields_may_sit_under_a_table(tmp_path: Path) -> None:
    path = tmp_path / "sample.toml"
    path.write_text('[sample]\nname = "x"\nsize = 3\n')
    assert load_config(Sample, path, table="sample").size == 3
    path.write_text('[sample]\nname = "x"\nsize = 0\n')
    with pytest.raises(ConfigError, match=r"sample\.toml: sample\.size must be an integer in 1\.\.4096"):
        load_config(Sample, path, table="sample")


def test_the_feature_loader_uses_the_same_rules(tmp_path: Path) -> None:
    path = tmp_path / "features.toml"
    path.write_text("crop_size = 96\n")
    assert load_feature_config(path, overrides={"padding_px": 0}) == FeatureConfig(crop_size=96, padding_px=0)
