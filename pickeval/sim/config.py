"""Configuration of a synthetic pick cell: frozen dataclasses, loadable from TOML with strict checks."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields, is_dataclass
from datetime import UTC, datetime
from importlib.resources import files
from pathlib import Path
from typing import Any, get_type_hints

from pickeval.schemas.classes import SEMANTIC_CLASSES

POLICIES = ("standard", "random")


class ConfigError(ValueError):
    """A cell configuration is invalid; the message names the file and the field."""


def _positive(value: float, name: str) -> None:
    if not value > 0:
        msg = f"{name} must be positive, got {value!r}"
        raise ConfigError(msg)


def _unit(value: float, name: str) -> None:
    if not 0.0 <= value <= 1.0:
        msg = f"{name} must lie in [0, 1], got {value!r}"
        raise ConfigError(msg)


@dataclass(frozen=True)
class CameraConfig:
    """Top-down pinhole camera over the tote; the image is ``width`` x ``height`` pixels."""

    width: int = 612
    height: int = 512
    fx: float = 900.0
    fy: float = 900.0
    cx: float = 306.0
    cy: float = 256.0
    floor_distance_m: float = 1.2  # camera to tote floor along the optical axis

    def __post_init__(self) -> None:
        for name in ("width", "height", "fx", "fy", "floor_distance_m"):
            _positive(getattr(self, name), f"camera.{name}")

    @property
    def metres_per_pixel(self) -> float:
        """Size of one pixel on the tote floor (the cell renders with weak perspective at the floor)."""
        return self.floor_distance_m / self.fx


@dataclass(frozen=True)
class ToteConfig:
    """Inner size of the tote and its wall."""

    length_m: float = 0.60  # along the image u axis
    width_m: float = 0.40  # along the image v axis
    wall_height_m: float = 0.25
    wall_thickness_m: float = 0.012
    min_items: int = 6  # refill when fewer items remain
    refill_items: int = 14  # items added at a refill
    initial_items: int = 20
    scenes_per_tote: int = 45  # then the tote leaves with what is left and a full one arrives

    def __post_init__(self) -> None:
        for name in ("length_m", "width_m", "wall_height_m", "wall_thickness_m"):
            _positive(getattr(self, name), f"tote.{name}")
        for name in ("min_items", "refill_items", "initial_items", "scenes_per_tote"):
            if getattr(self, name) < 1:
                msg = f"tote.{name} must be at least 1, got {getattr(self, name)!r}"
                raise ConfigError(msg)


def _default_cups() -> tuple[tuple[float, float], ...]:
    # A 2 x 4 array of cups, 30 mm pitch along the wrist axis, 28 mm across it.
    return tuple((x, y) for y in (-0.014, 0.014) for x in (-0.045, -0.015, 0.015, 0.045))


@dataclass(frozen=True)
class GripperConfig:
    """A rigid multi-cup gripper; every cup can be activated on its own."""

    cups: tuple[tuple[float, float], ...] = field(default_factory=_default_cups)  # (x, y) in m
    cup_radius_m: float = 0.010
    cup_force_n: float = 18.0  # lift force of one perfectly sealed cup
    stroke_m: float = 0.012  # bellows travel: how far a cup's contact may sit off the tool plane
    transport_accel_mps2: float = 6.0

    def __post_init__(self) -> None:
        if len(self.cups) < 1:
            msg = "gripper.cups must list at least one (x, y) cup position"
            raise ConfigError(msg)
        if len(self.cups) > 32:
            msg = f"gripper.cups holds {len(self.cups)} cups; the cup mask has room for 32"
            raise ConfigError(msg)
        for i, cup in enumerate(self.cups):
            if len(cup) != 2:
                msg = f"gripper.cups[{i}] must be an (x, y) pair in metres, got {cup!r}"
                raise ConfigError(msg)
        for name in ("cup_radius_m", "cup_force_n", "stroke_m"):
            _positive(getattr(self, name), f"gripper.{name}")


@dataclass(frozen=True)
class CatalogueConfig:
    """Which items the cell sees: relative weights of the semantic classes."""

    name: str = "items"
    mix: dict[str, float] = field(
        default_factory=lambda: {
            "box": 3.0,
            "envelope": 1.5,
            "poly_bag": 2.0,
            "bottle": 1.0,
            "cylinder": 1.0,
            "book": 1.0,
            "plush": 0.7,
            "transparent": 0.8,
            "irregular": 1.0,
        }
    )
    variant: str = "retail"  # retail items, or "packages" (shipping parcels: heavier, looser bags)

    def __post_init__(self) -> None:
        if not self.mix:
            msg = "catalogue.mix is empty; give at least one class with a positive weight"
            raise ConfigError(msg)
        for name, weight in self.mix.items():
            if name not in SEMANTIC_CLASSES:
                msg = f"catalogue.mix has unknown class {name!r}; classes: {', '.join(SEMANTIC_CLASSES)}"
                raise ConfigError(msg)
            if weight < 0:
                msg = f"catalogue.mix.{name} must not be negative, got {weight!r}"
                raise ConfigError(msg)
        if sum(self.mix.values()) <= 0:
            msg = "catalogue.mix has no positive weight"
            raise ConfigError(msg)
        if self.variant not in ("retail", "packages"):
            msg = f"catalogue.variant must be 'retail' or 'packages', got {self.variant!r}"
            raise ConfigError(msg)


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise and perception errors."""

    rgb_sigma: float = 3.0  # grey levels
    depth_sigma_mm: float = 1.2  # at the floor distance; grows with depth squared
    edge_hole_probability: float = 0.5  # share of depth-edge pixels that read invalid
    transparent_missing: float = 0.85  # share of a transparent item's depth that is missing
    dark_missing: float = 0.5  # share of a dark item's depth that is missing
    segmentation_error_rate: float = 0.05  # per segment: chance of a merge or split
    erosion_px: int = 2  # segment borders eroded by this many pixels
    min_segment_px: int = 150

    def __post_init__(self) -> None:
        for name in ("rgb_sigma", "depth_sigma_mm"):
            if getattr(self, name) < 0:
                msg = f"noise.{name} must not be negative, got {getattr(self, name)!r}"
                raise ConfigError(msg)
        for name in (
            "edge_hole_probability",
            "transparent_missing",
            "dark_missing",
            "segmentation_error_rate",
        ):
            _unit(getattr(self, name), f"noise.{name}")
        if self.erosion_px < 0 or self.min_segment_px < 1:
            msg = "noise.erosion_px must be >= 0 and noise.min_segment_px >= 1"
            raise ConfigError(msg)


@dataclass(frozen=True)
class ScheduleConfig:
    """Wall-clock time of the cell: cycle time, working shifts, idle gaps."""

    start: str = "2026-03-02T06:00:00+00:00"
    cycle_time_s: float = 11.0
    cycle_jitter_s: float = 2.5
    shift_start_hour: float = 6.0  # UTC
    shift_end_hour: float = 10.0
    idle_gap_probability: float = 0.01  # per scene: a stop (jam, tote starvation)
    idle_gap_mean_s: float = 420.0
    refill_gap_s: float = 90.0  # refill or tote exchange

    def __post_init__(self) -> None:
        try:
            parsed = datetime.fromisoformat(self.start)
        except ValueError as err:
            msg = (
                f"schedule.start must be an ISO date-time like 2026-03-02T06:00:00+00:00, got {self.start!r}"
            )
            raise ConfigError(msg) from err
        if parsed.tzinfo is None:
            msg = f"schedule.start must carry a time zone (e.g. +00:00), got {self.start!r}"
            raise ConfigError(msg)
        _positive(self.cycle_time_s, "schedule.cycle_time_s")
        if not 0 <= self.shift_start_hour < self.shift_end_hour <= 24:
            msg = "schedule.shift_start_hour and shift_end_hour must satisfy 0 <= start < end <= 24"
            raise ConfigError(msg)
        _unit(self.idle_gap_probability, "schedule.idle_gap_probability")
        if self.cycle_jitter_s < 0 or self.idle_gap_mean_s < 0 or self.refill_gap_s < 0:
            msg = "schedule.cycle_jitter_s, idle_gap_mean_s and refill_gap_s must not be negative"
            raise ConfigError(msg)

    @property
    def start_ns(self) -> int:
        parsed = datetime.fromisoformat(self.start).astimezone(UTC)
        return int(parsed.timestamp()) * 1_000_000_000 + parsed.microsecond * 1000


@dataclass(frozen=True)
class CellConfig:
    """One synthetic pick cell."""

    cell_id: str = "cell-a"
    seed: int = 0
    policy: str = "standard"
    candidates_per_segment: int = 3
    camera: CameraConfig = field(default_factory=CameraConfig)
    tote: ToteConfig = field(default_factory=ToteConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    catalogue: CatalogueConfig = field(default_factory=CatalogueConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            msg = f"policy must be one of {', '.join(POLICIES)}, got {self.policy!r}"
            raise ConfigError(msg)
        if not self.cell_id or any(c in self.cell_id for c in "/\\= "):
            msg = f"cell_id must be a non-empty name without '/', '\\\\', '=' or spaces, got {self.cell_id!r}"
            raise ConfigError(msg)
        if self.candidates_per_segment < 1:
            msg = f"candidates_per_segment must be at least 1, got {self.candidates_per_segment!r}"
            raise ConfigError(msg)
        tote_px_u = self.tote.length_m / self.camera.metres_per_pixel
        tote_px_v = self.tote.width_m / self.camera.metres_per_pixel
        if tote_px_u > self.camera.width - 8 or tote_px_v > self.camera.height - 8:
            msg = (
                f"tote ({self.tote.length_m} x {self.tote.width_m} m) does not fit the camera's view "
                f"({self.camera.width} x {self.camera.height} px at "
                f"{self.camera.metres_per_pixel * 1000:.2f} mm/px); "
                "raise camera.floor_distance_m or shrink the tote"
            )
            raise ConfigError(msg)


def _build(cls: type, data: dict[str, Any], prefix: str) -> Any:
    hints = get_type_hints(cls)
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        where = f"[{prefix}]" if prefix else "the top level"
        name = f"{prefix}.{unknown[0]}" if prefix else unknown[0]
        msg = f"unknown field {name} in {where}; known fields: {', '.join(sorted(known))}"
        raise ConfigError(msg)
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        hint = hints[name]
        full = f"{prefix}.{name}" if prefix else name
        if isinstance(hint, type) and is_dataclass(hint):
            if not isinstance(value, dict):
                msg = f"{full} must be a table, got {type(value).__name__}"
                raise ConfigError(msg)
            kwargs[name] = _build(hint, value, full)
        elif name == "cups":
            kwargs[name] = tuple(tuple(float(v) for v in cup) for cup in value)
        else:
            kwargs[name] = _coerce(value, hint, full)
    return cls(**kwargs)


def _coerce(value: Any, hint: Any, name: str) -> Any:
    if hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    if hint is int and (not isinstance(value, int) or isinstance(value, bool)):
        msg = f"{name} must be an integer, got {value!r}"
        raise ConfigError(msg)
    if hint is float:
        msg = f"{name} must be a number, got {value!r}"
        raise ConfigError(msg)
    if hint is str and not isinstance(value, str):
        msg = f"{name} must be a string, got {value!r}"
        raise ConfigError(msg)
    return value


def config_from_dict(data: dict[str, Any], *, source: str = "<dict>") -> CellConfig:
    try:
        return _build(CellConfig, data, "")
    except ConfigError as err:
        msg = f"{source}: {err}"
        raise ConfigError(msg) from err
    except TypeError as err:
        msg = f"{source}: {err}"
        raise ConfigError(msg) from err


def bundled_configs() -> list[str]:
    """Names of the configurations shipped with pickeval."""
    folder = files("pickeval.sim") / "configs"
    return sorted(e.name for e in folder.iterdir() if e.name.endswith(".toml"))


def load_config(path: str | Path) -> CellConfig:
    """Load a cell configuration from a TOML file, or by the name of a bundled one (``item-cell.toml``)."""
    path = Path(path)
    if path.exists():
        text = path.read_text()
    elif path.name in bundled_configs() and len(path.parts) == 1:
        text = (files("pickeval.sim") / "configs" / path.name).read_text()
    else:
        bundled = ", ".join(bundled_configs())
        msg = f"{path}: no such file, and no bundled configuration of that name (bundled: {bundled})"
        raise ConfigError(msg)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        msg = f"{path}: not valid TOML: {err}"
        raise ConfigError(msg) from err
    return config_from_dict(data, source=str(path))
