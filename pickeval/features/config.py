"""``FeatureConfig``: every knob of the expert features and the crops, checked on construction.

A TOML file may hold the fields at top level or under a ``[features]`` table::

    [features]
    crop_size = 128
    padding_px = 30
    workers = 2

`load_feature_config` reads one, with overrides (the command line's options) checked like the file.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Annotated, Any, Literal

from pickeval.config import Range, check_fields, load_config
from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

__all__ = ["CropCodec", "FeatureConfig", "load_feature_config"]

CropCodec = Literal["zstd1", "lz4", "png"]
"""Crop blob codecs: the codecs of `pickeval.schemas.images.CODECS` (a test keeps the two equal)."""

Px = Annotated[int, Range(1, 50)]


@dataclass(frozen=True)
class FeatureConfig:
    # --- crops -----------------------------------------------------------------------------------
    crop_size: Annotated[int, Range(16, 2048)] = 224  # side of the square crops in px (96/128 on CPU)
    padding_px: Annotated[int, Range(0, 1000)] = 50  # around the target's bounding box, native res.
    global_view: bool = False  # also store the whole scene (variant 'global'), for the ablation
    # Also store crop_size px of the camera's own pixels at the pick point (variant 'native'): the
    # fine texture the local crop's shrinking averages away.
    native_view: bool = False
    pick_square_px: Annotated[int, Range(1, 2048)] = 5  # side of the pick-location square, crop px
    # The pick-location image: a square at the pick point (the paper's form, the default), or with the
    # active cups' footprints drawn too (value 128), for the ablation (see pickeval.features.crops).
    pick_image_cups: bool = False
    compute_crops: bool = True
    codec: CropCodec = "lz4"  # lz4: faster than zstd1, blobs ~30-40% larger
    crop_row_group_rows: Annotated[int, Range(1, 1_000_000)] = 32  # a data loader reads a few crops
    # --- expert features -------------------------------------------------------------------------
    floor_percentile: Annotated[float, Range(50, 100)] = 98.0  # far end of the background depth
    floor_band_mm: Annotated[float, Range(0, 10_000, min_open=True)] = 100.0  # may be floor, far end
    floor_tolerance_mm: Annotated[float, Range(0, 1000, min_open=True)] = 15.0  # floor, this close
    ring_samples: Annotated[int, Range(8, 720)] = 72  # angular samples of each cup's ring (SuctionNet)
    surface_radius_px: Px = 7  # half side of the patch for the normal, curvature and gradient
    on_target_min_share: Annotated[float, Range(0.5, 1, min_open=True)] = 0.98  # cup "wholly" on it
    neighbour_radius_m: Annotated[float, Range(0, 10, min_open=True)] = 0.05  # neighbours_in_radius
    occlusion_margin_mm: Annotated[float, Range(0, 1000)] = 5.0  # a neighbour this much higher occludes
    # How far outside the target's border an occluder is looked for. It must exceed the gap the
    # segmentation leaves between touching items: 2 x erosion + 1 px straight across, up to 9 / sqrt(2)
    # ~ 6.4 px diagonally on the bundled cells (erosion 2 px); a smaller reach never sees a neighbour.
    occlusion_ring_px: Px = 8
    # --- execution -------------------------------------------------------------------------------
    workers: Annotated[int, Range(1, 1024)] = 1
    batch_picks: Annotated[int, Range(1, 1_000_000)] = 256  # picks per task (and per output file)

    def __post_init__(self) -> None:
        check_fields(self)
        if self.pick_square_px > self.crop_size:
            msg = (
                f"FeatureConfig.pick_square_px = {self.pick_square_px} must not exceed "
                f"crop_size = {self.crop_size}"
            )
            raise ConfigError(msg)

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
        names = (
            "crop_size",
            "padding_px",
            "global_view",
            "native_view",
            "pick_square_px",
            "pick_image_cups",
            "codec",
        )
        values = asdict(self)
        return {name: values[name] for name in names}


def load_feature_config(
    source: Path | FeatureConfig | None = None,
    *,
    overrides: Mapping[str, object] | None = None,
    overrides_origin: str = "overrides",
) -> FeatureConfig:
    """Feature settings from a TOML file (fields at top level or under ``[features]``), a base config,
    or the defaults (``None``); ``overrides`` win and are checked like the file's values."""
    base = FeatureConfig() if source is None else source
    return load_config(
        FeatureConfig, base, overrides=overrides, overrides_origin=overrides_origin, table="features"
    )
