"""One scene as the features see it (decoded images, segments, picks) and what all its picks share.

``SceneObservation`` holds what the cell logged for a scene; ``SceneContext`` derives, once per scene,
what every pick of the scene needs (floor, tote rectangle, heights, per-instance statistics).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from pickeval.features.depth import depth_to_mm, height_m
from pickeval.features.stats import distinct
from pickeval.features.target import locate_target
from pickeval.features.tote import ToteRect, estimate_floor
from pickeval.schemas.images import ImageCodecError, decode_image

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

    import pyarrow as pa

    from pickeval.features.config import FeatureConfig
    from pickeval.features.target import TargetRegion
    from pickeval.schemas.camera import Intrinsics

T = TypeVar("T")

_RANK_GRID = 4  # mean heights of the other segments, for the height rank, from a 4-px grid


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
    gripper_cups: int  # cups with logged geometry; cup_mask bits beyond them are ignored
    cup_x: np.ndarray
    cup_y: np.ndarray
    cup_radius: float
    score: float
    source_id: str = ""  # the lake source of the picks row: its rows are stale once the source changes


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
        blobs: Mapping[str, bytes | pa.Buffer | None],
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

    @cached_property
    def max_instance_id(self) -> int:
        """The largest id of the instance image (0 without one); once per scene, for the features'
        per-instance statistics and the crops' class lookup."""
        if self.instances is None or not self.instances.size:
            return 0
        return int(self.instances.max())

    @cached_property
    def class_lut(self) -> np.ndarray:
        """``uint8`` lookup from instance id to semantic class + 1 (0 = background or unknown); once
        per scene, shared by the picks' crops."""
        top = max([*self.segment_class, 0, self.max_instance_id])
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
    depth_mm: np.ndarray | None
    item_count: int  # segments with pixels on a 2-px grid of the instance image
    instance_mean_height: np.ndarray | None  # metres per instance id, from a 4-px grid; NaN unknown
    instances: np.ndarray | None = None
    _regions: dict[int, TargetRegion | None] = field(default_factory=dict, repr=False)
    _per_target: dict[tuple[str, int], Any] = field(default_factory=dict, repr=False)

    def target_region(self, instance_id: int) -> TargetRegion | None:
        """The segment's bounding box and mask (``None`` when absent), located once per scene: the
        features and the crops of a pick both need it."""
        if instance_id not in self._regions:
            found = locate_target(self.instances, instance_id) if self.instances is not None else None
            self._regions[instance_id] = found
        return self._regions[instance_id]

    def once(self, name: str, instance_id: int, compute: Callable[[], T]) -> T:
        """``compute()`` for segment ``instance_id``, computed on the first call of ``name`` for it and
        kept for the scene: what depends on the target alone is shared by every pick on it."""
        key = (name, instance_id)
        if key not in self._per_target:
            self._per_target[key] = compute()
        value: T = self._per_target[key]
        return value

    def heights(self, y0: int, y1: int, x0: int, x1: int) -> np.ndarray:
        """Heights above the floor in metres over a window (NaN invalid); needs depth."""
        assert self.depth_mm is not None
        return height_m(self.depth_mm[y0:y1, x0:x1], self.floor_mm)

    def height_rank(self, instance_id: int, mean_height: float) -> float:
        """Rank of a segment of ``mean_height`` among the others, 1 = highest; NaN when unknown."""
        means = self.instance_mean_height
        if means is None or not np.isfinite(mean_height):
            return float("nan")
        # The others: every id but the background and the segment itself (NaN, unknown, is never higher).
        higher = int(np.count_nonzero(means[1:] > mean_height))
        if 0 < instance_id < means.size and means[instance_id] > mean_height:
            higher -= 1
        return float(1 + higher)

    @classmethod
    def from_observation(cls, obs: SceneObservation, config: FeatureConfig) -> SceneContext:
        depth, instances = obs.depth_mm, obs.instances
        floor_mm = float("nan")
        tote: ToteRect | None = None
        if depth is not None:
            floor = estimate_floor(
                depth,
                instances if instances is not None and instances.shape == depth.shape else None,
                percentile=config.floor_percentile,
                band_mm=config.floor_band_mm,
                tolerance_mm=config.floor_tolerance_mm,
            )
            floor_mm, tote = floor.depth_mm, floor.tote
        item_count = 0
        mean_height: np.ndarray | None = None
        if instances is not None:
            top = obs.max_instance_id + 1
            # Distinct ids by a sort: a fifth of the time of a bincount over the grid.
            item_count = int(np.count_nonzero(distinct(instances[::2, ::2])))
            if depth is not None and depth.shape == instances.shape:
                ids = instances[::_RANK_GRID, ::_RANK_GRID].ravel()
                sample = depth[::_RANK_GRID, ::_RANK_GRID].ravel()
                valid = sample != 0
                valid_ids = ids[valid].astype(np.intp)  # cast once for both counts
                sums = np.bincount(valid_ids, weights=sample[valid], minlength=top)
                counts = np.bincount(valid_ids, minlength=top)
                with np.errstate(invalid="ignore", divide="ignore"):
                    mean_depth = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
                mean_height = (floor_mm - mean_depth) / 1000.0
        return cls(
            floor_mm=floor_mm,
            tote=tote,
            depth_mm=depth,
            item_count=item_count,
            instance_mean_height=mean_height,
            instances=instances,
        )
