"""Configuration of a synthetic pick cell: frozen dataclasses, loaded from TOML by `pickeval.config`.

Types and ranges of the fields are checked by `pickeval.config.check_fields` (from a file, from Python and
through ``dataclasses.replace`` alike); ``__post_init__`` adds the rules that involve several fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib.resources import files
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal, get_args

from pickeval import config as strict
from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError
from pickeval.schemas.camera import Intrinsics
from pickeval.schemas.classes import SEMANTIC_CLASSES

if TYPE_CHECKING:
    from collections.abc import Mapping

__all__ = [
    "POLICIES",
    "CameraConfig",
    "CatalogueConfig",
    "CellConfig",
    "GripperConfig",
    "NoiseConfig",
    "Policy",
    "ScheduleConfig",
    "ToteConfig",
    "bundled_configs",
    "config_from_dict",
    "load_cell_config",
]

Policy = Literal["standard", "random", "uniform", "epsilon-greedy", "softmax"]
"""How the picker chooses among the candidates: the best score (``standard``), a uniformly drawn one
(``random``, or its alias ``uniform``), the best but a uniformly drawn one with probability
``policy_epsilon`` (``epsilon-greedy``), or one drawn with weights ``exp(score / policy_temperature)``
(``softmax``). Each logs the propensity of its choice (`pickeval.sim.picker.choose`)."""
POLICIES: tuple[str, ...] = get_args(Policy)
Variant = Literal["retail", "packages"]
"""Retail items, or shipping parcels (heavier, looser bags)."""

# Sane bounds, wide enough for any real cell: they catch typos and units (mm for m), not designs.
Pixels = Annotated[int, Range(16, 16384)]
Metres = Annotated[float, Range(0, 20, min_open=True)]
Share = Annotated[float, Range(0, 1)]
Count = Annotated[int, Range(1, 100_000)]
Seconds = Annotated[float, Range(0, 7 * 86_400)]
Hour = Annotated[float, Range(0, 24)]
CupCoordinate = Annotated[float, Range(-1, 1)]  # metres from the tool centre


@dataclass(frozen=True)
class CameraConfig:
    """Top-down pinhole camera over the tote; the image is ``width`` x ``height`` pixels."""

    width: Pixels = 612
    height: Pixels = 512
    fx: Annotated[float, Range(1, 100_000)] = 900.0  # focal lengths in pixels
    fy: Annotated[float, Range(1, 100_000)] = 900.0
    cx: Annotated[float, Range(0, 16384)] = 306.0  # principal point in pixels
    cy: Annotated[float, Range(0, 16384)] = 256.0
    floor_distance_m: Metres = 1.2  # camera to tote floor along the optical axis

    def __post_init__(self) -> None:
        check_fields(self)

    @property
    def metres_per_pixel(self) -> float:
        """Size of one pixel on the tote floor (the cell renders with weak perspective at the floor)."""
        return self.floor_distance_m / self.fx

    @property
    def intrinsics(self) -> Intrinsics:
        """The camera as its CameraInfo messages describe it."""
        return Intrinsics(self.fx, self.fy, self.cx, self.cy, self.width, self.height)


@dataclass(frozen=True)
class ToteConfig:
    """Inner size of the tote and its wall."""

    length_m: Metres = 0.60  # along the image u axis
    width_m: Metres = 0.40  # along the image v axis
    wall_height_m: Metres = 0.25
    wall_thickness_m: Metres = 0.012
    min_items: Count = 6  # refill when fewer items remain
    refill_items: Count = 14  # items added at a refill
    initial_items: Count = 20
    scenes_per_tote: Count = 45  # then the tote leaves with what is left and a full one arrives

    def __post_init__(self) -> None:
        check_fields(self)


def _default_cups() -> tuple[tuple[float, float], ...]:
    # A 2 x 4 array of cups, 30 mm pitch along the wrist axis, 28 mm across it.
    return tuple((x, y) for y in (-0.014, 0.014) for x in (-0.045, -0.015, 0.015, 0.045))


@dataclass(frozen=True)
class GripperConfig:
    """A rigid multi-cup gripper; every cup can be activated on its own."""

    cups: tuple[tuple[CupCoordinate, CupCoordinate], ...] = field(default_factory=_default_cups)  # (x, y)
    cup_radius_m: Annotated[float, Range(0, 0.5, min_open=True)] = 0.010
    cup_force_n: Annotated[float, Range(0, 10_000, min_open=True)] = 18.0  # one perfectly sealed cup
    stroke_m: Annotated[float, Range(0, 1, min_open=True)] = 0.012  # bellows travel off the tool plane
    transport_accel_mps2: Annotated[float, Range(0, 1000, min_open=True)] = 6.0

    def __post_init__(self) -> None:
        check_fields(self)
        if len(self.cups) < 1:
            msg = "gripper.cups must list at least one (x, y) cup position"
            raise ConfigError(msg)
        if len(self.cups) > 32:
            msg = f"gripper.cups holds {len(self.cups)} cups; the cup mask has room for 32"
            raise ConfigError(msg)


@dataclass(frozen=True)
class CatalogueConfig:
    """Which items the cell sees: relative weights of the semantic classes."""

    name: str = "items"
    mix: dict[str, Annotated[float, Range(0, 1e6)]] = field(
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
    variant: Variant = "retail"

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.mix:
            msg = "catalogue.mix is empty; give at least one class with a positive weight"
            raise ConfigError(msg)
        for name in self.mix:
            if name not in SEMANTIC_CLASSES:
                msg = f"catalogue.mix has unknown class {name!r}; classes: {', '.join(SEMANTIC_CLASSES)}"
                raise ConfigError(msg)
        if sum(self.mix.values()) <= 0:
            msg = "catalogue.mix has no positive weight"
            raise ConfigError(msg)


@dataclass(frozen=True)
class NoiseConfig:
    """Sensor noise and perception errors."""

    rgb_sigma: Annotated[float, Range(0, 255)] = 3.0  # grey levels
    depth_sigma_mm: Annotated[float, Range(0, 1000)] = 1.2  # at the floor distance; grows with depth²
    edge_hole_probability: Share = 0.5  # share of depth-edge pixels that read invalid
    transparent_missing: Share = 0.85  # share of a transparent item's depth that is missing
    dark_missing: Share = 0.5  # share of a dark item's depth that is missing
    segmentation_error_rate: Share = 0.05  # per segment: chance of a merge or split
    erosion_px: Annotated[int, Range(0, 100)] = 2  # segment borders eroded by this many pixels
    min_segment_px: Annotated[int, Range(1, 1_000_000)] = 150

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class ScheduleConfig:
    """Wall-clock time of the cell: cycle time, working shifts, idle gaps."""

    start: str = "2026-03-02T06:00:00+00:00"
    cycle_time_s: Annotated[float, Range(0, 86_400, min_open=True)] = 11.0
    cycle_jitter_s: Seconds = 2.5
    shift_start_hour: Hour = 6.0  # UTC
    shift_end_hour: Hour = 10.0
    idle_gap_probability: Share = 0.01  # per scene: a stop (jam, tote starvation)
    idle_gap_mean_s: Seconds = 420.0
    refill_gap_s: Seconds = 90.0  # refill or tote exchange

    def __post_init__(self) -> None:
        check_fields(self)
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
        if not self.shift_start_hour < self.shift_end_hour:
            msg = (
                f"schedule.shift_start_hour ({self.shift_start_hour}) must come before "
                f"schedule.shift_end_hour ({self.shift_end_hour})"
            )
            raise ConfigError(msg)

    @property
    def start_ns(self) -> int:
        parsed = datetime.fromisoformat(self.start).astimezone(UTC)
        return int(parsed.timestamp()) * 1_000_000_000 + parsed.microsecond * 1000


@dataclass(frozen=True)
class CellConfig:
    """One synthetic pick cell."""

    cell_id: str = "cell-a"
    seed: Annotated[int, Range(0, 2**63 - 1)] = 0
    policy: Policy = "standard"
    policy_epsilon: Share = 0.1  # epsilon-greedy only: the share of uniformly drawn picks
    # softmax only: the temperature over the picker's scores (which spread over about 0.1 .. 1)
    policy_temperature: Annotated[float, Range(0, 100, min_open=True)] = 0.1
    candidates_per_segment: Annotated[int, Range(1, 64)] = 3
    # Log every candidate's outcome distribution per scene (CandidateTruth on /sim/candidate_truth): the
    # exact one-step truth of any policy as the picker. Off by default: it evaluates the physics once
    # per candidate (about 20 a scene) instead of once a scene.
    candidate_truth: bool = False
    camera: CameraConfig = field(default_factory=CameraConfig)
    tote: ToteConfig = field(default_factory=ToteConfig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    catalogue: CatalogueConfig = field(default_factory=CatalogueConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.cell_id or any(c in self.cell_id for c in "/\\= "):
            msg = f"cell_id must be a non-empty name without '/', '\\\\', '=' or spaces, got {self.cell_id!r}"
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


def config_from_dict(data: Mapping[str, object], *, source: str = "<dict>") -> CellConfig:
    """A cell configuration from parsed TOML; ``source`` names the file in errors."""
    return strict.load_config(CellConfig, data, origin=source)


def bundled_configs() -> list[str]:
    """Names of the configurations shipped with pickeval."""
    folder = files("pickeval.sim") / "configs"
    return sorted(e.name for e in folder.iterdir() if e.name.endswith(".toml"))


def load_cell_config(path: str | Path) -> CellConfig:
    """Load a cell configuration from a TOML file, or by the name of a bundled one (``item-cell.toml``,
    or ``item-cell`` as the model configurations are named)."""
    path = Path(path)
    if path.exists():
        return strict.load_config(CellConfig, path)
    if len(path.parts) == 1:
        # A bare name that is not a file here: a bundled configuration, with or without its suffix.
        name = path.name if path.name.endswith(".toml") else f"{path.name}.toml"
        if name in bundled_configs():
            text = (files("pickeval.sim") / "configs" / name).read_text(encoding="utf-8")
            return strict.loads_config(CellConfig, text, origin=name)
    bundled = ", ".join(bundled_configs())
    msg = f"{path}: no such file, and no bundled configuration of that name (bundled: {bundled})"
    raise ConfigError(msg)
