"""One scene as the features see it (decoded images, segments, picks) and what all its picks share.

``SceneObservation`` holds what the cell logged for a scene; ``SceneContext`` derives, once per scene,
what every pick of the scene needs (floor, tote rectangle, heights, per-instance statistics).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from pickeval.features.depth import (
    ToteRect,
    depth_to_mm,
    estimate_floor_mm,
    estimate_tote_rect,
    height_m,
)
from pickeval.schemas.images import ImageCodecError, decode_image

if TYPE_CHECKING:
    from pickeval.features.config import FeatureConfig

_RANK_SUBSAMPLE = 2  # mean heights for the height rank from every 2nd row and column


@dataclass(frozen=True)
class Intrinsics:
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int


@dataclass(frozen=True)
class Pick:
    """The executed candidate of one pick, as logged (camera frame, metres, radians)."""

    pick_id: str
    scene_id: str
    target_instance_id: int
    pixel_u: float
    pixel_v: float
    z: float  # depth of the pick point along the optical axis
    approach: tuple[float, float, float]  # unit vector into the surface, camera frame
    wrist_rotation: float
    cup_mask: int
    cup_count: int
    cup_x: np.ndarray
    cup_y: np.ndarray
    cup_radius: float
    score: float


@dataclass
class SceneObservation:
    """Decoded images and segments of one scene; an image is ``None`` when the scene lacks it."""

    scene_id: str
    intrinsics: Intrinsics | None
    rgb: np.ndarray | None
    depth_mm: np.ndarray | None
    instances: np.ndarray | None
    segment_class: dict[int, int] = field(default_factory=dict)
    segment_confidence: dict[int, float] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)  # e.g. "bad_image:depth", recorded per pick

    @classmethod
    def from_blobs(
        cls,
        scene_id: str,
        blobs: dict[str, bytes | None],
        intrinsics: Intrinsics | None,
        segments: tuple[dict[int, int], dict[int, float]],
    ) -> SceneObservation:
        """Decode a ``scene_images`` row; an undecodable or misshapen image becomes ``None`` and a
        ``bad_image:<field>`` problem."""
        problems: list[str] = []
        images: dict[str, np.ndarray | None] = {}
        expected = None
        if intrinsics is not None and intrinsics.width > 0 and intrinsics.height > 0:
            expected = (intrinsics.height, intrinsics.width)
        for name, ndim, dtypes in (
            ("rgb", 3, (np.uint8,)),
            ("depth", 2, (np.uint16, np.float32)),
            ("instances", 2, (np.uint16,)),
        ):
            blob = blobs.get(name)
            image: np.ndarray | None = None
            if blob is not None:
                try:
                    image = decode_image(blob)
                except (ImageCodecError, ValueError):
                    image = None
                ok = (
                    image is not None
                    and image.ndim == ndim
                    and image.dtype in dtypes
                    and (expected is None or image.shape[:2] == expected)
                )
                if not ok:
                    problems.append(f"bad_image:{name}")
                    image = None
            images[name] = image
        depth = images["depth"]
        if intrinsics is not None and expected is None:
            shapes = [image.shape[:2] for image in images.values() if image is not None]
            if shapes:
                intrinsics = replace(intrinsics, height=shapes[0][0], width=shapes[0][1])
        return cls(
            scene_id=scene_id,
            intrinsics=intrinsics,
            rgb=images["rgb"],
            depth_mm=depth_to_mm(depth) if depth is not None else None,
            instances=images["instances"],
            segment_class=segments[0],
            segment_confidence=segments[1],
            problems=problems,
        )

    def class_lut(self) -> np.ndarray:
        """``uint8`` lookup from instance id to semantic class + 1 (0 = background or unknown)."""
        top = max([*self.segment_class, 0])
        if self.instances is not None and self.instances.size:
            top = max(top, int(self.instances.max()))
        lut = np.zeros(top + 1, dtype=np.uint8)
        for instance_id, cls in self.segment_class.items():
            if 0 < instance_id <= top and 0 <= cls < 255:
                lut[instance_id] = cls + 1
        return lut


@dataclass
class SceneContext:
    """What every pick of a scene shares, computed once."""

    floor_mm: float  # NaN without depth
    tote: ToteRect | None  # None without depth
    heights: np.ndarray | None  # float32 metres above the floor, NaN invalid; None without depth
    instance_pixels: np.ndarray | None  # pixel count per instance id (index = id); None without instances
    instance_mean_height: np.ndarray | None  # mean height per instance id, NaN where unknown

    @property
    def item_count(self) -> int:
        if self.instance_pixels is None:
            return 0
        return int(np.count_nonzero(self.instance_pixels[1:]))

    def height_rank(self, instance_id: int) -> float:
        """1 = highest segment; NaN when the target's mean height is unknown."""
        means = self.instance_mean_height
        if means is None or instance_id >= means.size or not np.isfinite(means[instance_id]):
            return float("nan")
        present = means[1:]
        present = present[np.isfinite(present)]
        return float(1 + np.count_nonzero(present > means[instance_id]))

    @classmethod
    def from_observation(cls, obs: SceneObservation, config: FeatureConfig) -> SceneContext:
        floor_mm = float("nan")
        tote: ToteRect | None = None
        heights: np.ndarray | None = None
        if obs.depth_mm is not None:
            floor_mm = estimate_floor_mm(obs.depth_mm, percentile=config.floor_percentile)
            tote = estimate_tote_rect(
                obs.depth_mm, obs.instances, floor_mm, tolerance_mm=config.floor_tolerance_mm
            )
            heights = height_m(obs.depth_mm, floor_mm)
        pixels: np.ndarray | None = None
        mean_height: np.ndarray | None = None
        if obs.instances is not None:
            flat = obs.instances.ravel()
            pixels = np.bincount(flat, minlength=2)
            if heights is not None and obs.instances.shape == heights.shape:
                step = _RANK_SUBSAMPLE
                ids = obs.instances[::step, ::step].ravel()
                sub = heights[::step, ::step].ravel()
                valid = np.isfinite(sub)
                sums = np.bincount(ids[valid], weights=sub[valid], minlength=pixels.size)
                counts = np.bincount(ids[valid], minlength=pixels.size)
                with np.errstate(invalid="ignore", divide="ignore"):
                    mean_height = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
        return cls(
            floor_mm=floor_mm,
            tote=tote,
            heights=heights,
            instance_pixels=pixels,
            instance_mean_height=mean_height,
        )
