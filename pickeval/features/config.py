"""``FeatureConfig``: every knob of the expert features and the crops, checked on construction.

A TOML file may hold the fields at top level or under a ``[features]`` table::

    [features]
    crop_size = 128
    padding_px = 50
    workers = 2
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, fields, replace
from typing import TYPE_CHECKING, Any

from pickeval.schemas.images import CODECS

if TYPE_CHECKING:
    from pathlib import Path


class FeatureConfigError(ValueError):
    """A feature configuration value or file is invalid."""


@dataclass(frozen=True)
class FeatureConfig:
    # --- crops -----------------------------------------------------------------------------------
    crop_size: int = 224  # side of the square crops in pixels (96 or 128 for CPU work)
    padding_px: int = 50  # added around the target's bounding box at native resolution
    global_view: bool = False  # also store the whole scene (variant 'global'), for the ablation
    pick_square_px: int = 5  # side of the pick-location square, in crop pixels
    pick_image_cups: bool = False  # draw the active cups' footprints (value 128) in the pick image
    compute_crops: bool = True
    codec: str = "lz4"  # crop blob codec (pickeval.schemas.images); lz4: faster than zstd1, ~30-40% larger
    crop_row_group_rows: int = 32  # small row groups: a data loader reads a few crops at a time
    # --- expert features -------------------------------------------------------------------------
    floor_percentile: float = 98.0  # the far end of the background depth (see pickeval.features.tote)
    floor_band_mm: float = 100.0  # background this close to the far end may be tote floor
    floor_tolerance_mm: float = 15.0  # pixels this close to a far-end floor are floor
    ring_samples: int = 72  # angular samples of each cup's ring (as in SuctionNet)
    surface_radius_px: int = 7  # half side of the patch for the normal, curvature and gradient
    on_target_min_share: float = 0.98  # a cup is "wholly" on a segment at this footprint share
    neighbour_radius_m: float = 0.05  # radius around the pick point for neighbours_in_radius
    occlusion_margin_mm: float = 5.0  # a neighbour this much higher than the target border occludes it
    occlusion_ring_px: int = 3  # width of the ring outside the target inspected for occluders
    # --- execution -------------------------------------------------------------------------------
    workers: int = 1
    batch_picks: int = 256  # picks per task (and per output file) of the process pool

    def __post_init__(self) -> None:
        checks: list[tuple[str, bool, str]] = [
            ("crop_size", 16 <= self.crop_size <= 2048, "an integer in 16..2048 (224, or 96/128 on CPU)"),
            ("padding_px", 0 <= self.padding_px <= 1000, "an integer in 0..1000"),
            ("pick_square_px", 1 <= self.pick_square_px <= self.crop_size, "in 1..crop_size"),
            ("codec", self.codec in CODECS, f"one of {', '.join(CODECS)}"),
            ("crop_row_group_rows", self.crop_row_group_rows >= 1, "at least 1"),
            ("floor_percentile", 50.0 <= self.floor_percentile <= 100.0, "a percentile in 50..100"),
            ("floor_band_mm", self.floor_band_mm > 0, "positive"),
            ("floor_tolerance_mm", self.floor_tolerance_mm > 0, "positive"),
            ("ring_samples", 8 <= self.ring_samples <= 720, "an integer in 8..720"),
            ("surface_radius_px", 1 <= self.surface_radius_px <= 50, "an integer in 1..50"),
            ("on_target_min_share", 0.5 < self.on_target_min_share <= 1.0, "in (0.5, 1]"),
            ("neighbour_radius_m", self.neighbour_radius_m > 0, "positive"),
            ("occlusion_margin_mm", self.occlusion_margin_mm >= 0, "zero or positive"),
            ("occlusion_ring_px", 1 <= self.occlusion_ring_px <= 50, "an integer in 1..50"),
            ("workers", self.workers >= 1, "at least 1"),
            ("batch_picks", self.batch_picks >= 1, "at least 1"),
        ]
        for name, ok, expected in checks:
            if not ok:
                msg = f"FeatureConfig.{name} = {getattr(self, name)!r}: must be {expected}"
                raise FeatureConfigError(msg)

    @classmethod
    def from_toml(cls, path: Path, **overrides: Any) -> FeatureConfig:
        """Read a TOML file (fields at top level or under ``[features]``); ``overrides`` win."""
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError as err:
            msg = f"{path}: feature config file not found; pass an existing TOML file"
            raise FeatureConfigError(msg) from err
        except tomllib.TOMLDecodeError as err:
            msg = f"{path}: not valid TOML ({err}); fix the syntax"
            raise FeatureConfigError(msg) from err
        table = data.get("features", data)
        if not isinstance(table, dict):
            msg = f"{path}: [features] must be a table of settings"
            raise FeatureConfigError(msg)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(table) - known)
        if unknown:
            msg = (
                f"{path}: unknown feature setting(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}"
            )
            raise FeatureConfigError(msg)
        try:
            return cls(**{**table, **overrides})
        except FeatureConfigError as err:
            msg = f"{path}: {err}"
            raise FeatureConfigError(msg) from err

    def with_options(self, **overrides: Any) -> FeatureConfig:
        """A copy with the given fields replaced (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in overrides.items() if v is not None})

    def feature_params(self) -> dict[str, Any]:
        """The settings that change expert feature values (recorded in the file metadata)."""
        names = (
            "floor_percentile",
            "floor_band_mm",
            "floor_tolerance_mm",
            "ring_samples",
            "surface_radius_px",
            "on_target_min_share",
            "neighbour_radius_m",
            "occlusion_margin_mm",
            "occlusion_ring_px",
        )
        values = asdict(self)
        return {name: values[name] for name in names}

    def crop_params(self) -> dict[str, Any]:
        """The settings that change crop contents (recorded in the file metadata)."""
        names = ("crop_size", "padding_px", "global_view", "pick_square_px", "pick_image_cups", "codec")
        values = asdict(self)
        return {name: values[name] for name in names}
