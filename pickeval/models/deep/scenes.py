"""Pretraining data: the lake's scene images as a stream of aligned multimodal crops.

`ScenePretrainData` is a torch ``IterableDataset`` over ``scene_images``: RGB, depth, and the instance
image painted with the ``segments`` classes into a semantic map (0 background or unknown, class + 1;
`SceneObservation.class_lut`). Each scene becomes one sample: a random resized crop (scale 0.2-1 of the
image, aspect 3/4-4/3, as MultiMAE) and a horizontal flip with probability 1/2, the same window and flip
for every modality, resized to ``image_size`` (RGB by area averaging, depth and classes by nearest
neighbour so that invalid depth stays exactly 0 and labels stay labels; the classes at
``image_size / semseg_stride``).

Streaming, never the whole lake in memory: the scenes are grouped by the ``scene_images`` row group
that holds them (a few scenes each); an epoch visits the partitions in a seeded random order and the
row groups of each in a seeded random order, and worker ``w`` of ``W`` (``get_worker_info``) takes
every ``W``-th row group, so workers read disjoint row groups and hold one at a time, plus the
segments of the partition at hand. Scenes lacking one of the modalities, or with images of different
sizes, are skipped.

Samples are dicts of tensors: ``rgb`` ``(3, S, S)`` (`normalise_rgb`), ``depth`` ``(1, S, S)``
(`standardise_depth` over valid pixels), ``depth_valid`` ``(1, S, S)`` and ``semseg``
``(S / stride, S / stride)`` long: what `MultiMAEPretrain` takes after the default collation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated

import cv2
import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError, LakeError
from pickeval.features.pipeline import SEGMENT_COLUMNS, segments_by_scene
from pickeval.features.scene import SceneObservation
from pickeval.lake.images import ImageLocation, index_images, iter_blobs
from pickeval.lake.reader import read_files
from pickeval.lake.store import Lake
from pickeval.models.deep.normalise import normalise_rgb, standardise_depth

if TYPE_CHECKING:
    from collections.abc import Collection, Iterator
    from pathlib import Path

    from pickeval.lake.layout import Partition

SCENE_MODALITIES = ("rgb", "depth", "semseg")
_SEGMENT_CACHE = 2  # partitions whose segments a worker keeps


@dataclass(frozen=True)
class SceneCropConfig:
    """How a scene becomes a training sample (MultiMAE's pretraining augmentation)."""

    image_size: Annotated[int, Range(8, 4096)] = 224
    semseg_stride: Annotated[int, Range(1, 64)] = 4
    min_scale: Annotated[float, Range(0, 1, min_open=True)] = 0.2  # share of the image area
    max_scale: Annotated[float, Range(0, 1, min_open=True)] = 1.0
    min_ratio: Annotated[float, Range(0, 100, min_open=True)] = 3 / 4  # width / height
    max_ratio: Annotated[float, Range(0, 100, min_open=True)] = 4 / 3
    flip: Annotated[float, Range(0, 1)] = 0.5

    def __post_init__(self) -> None:
        check_fields(self)
        if self.min_scale > self.max_scale or self.min_ratio > self.max_ratio:
            msg = "SceneCropConfig: min_scale / min_ratio must not exceed max_scale / max_ratio"
            raise ConfigError(msg)
        if self.image_size % self.semseg_stride:
            msg = (
                f"SceneCropConfig.image_size: {self.image_size} is not a multiple of "
                f"semseg_stride {self.semseg_stride}"
            )
            raise ConfigError(msg)


@dataclass(frozen=True)
class CropWindow:
    top: int
    left: int
    height: int
    width: int
    flip: bool


def crop_window(rng: np.random.Generator, height: int, width: int, config: SceneCropConfig) -> CropWindow:
    """A random window of ``config``'s area share and aspect ratio inside a ``height x width`` image
    (ten tries, then the largest centred window of an allowed ratio, as torchvision's RandomResizedCrop)."""
    area = height * width
    log_lo, log_hi = math.log(config.min_ratio), math.log(config.max_ratio)
    flip = bool(rng.random() < config.flip)
    for _ in range(10):
        target = area * rng.uniform(config.min_scale, config.max_scale)
        ratio = math.exp(rng.uniform(log_lo, log_hi))
        w = round(math.sqrt(target * ratio))
        h = round(math.sqrt(target / ratio))
        if 0 < w <= width and 0 < h <= height:
            top = int(rng.integers(0, height - h + 1))
            left = int(rng.integers(0, width - w + 1))
            return CropWindow(top, left, h, w, flip)
    ratio = min(max(width / height, config.min_ratio), config.max_ratio)
    if width / height > ratio:
        h, w = height, round(height * ratio)
    else:
        h, w = round(width / ratio), width
    return CropWindow((height - h) // 2, (width - w) // 2, h, w, flip)


def crop_scene(
    rgb: np.ndarray, depth_mm: np.ndarray, classes: np.ndarray, window: CropWindow, config: SceneCropConfig
) -> dict[str, torch.Tensor]:
    """One sample from full-size ``rgb`` ``(H, W, 3)``, ``depth_mm`` ``(H, W)`` and the semantic map
    ``classes`` ``(H, W)``, all cut by the same ``window``."""
    size, label_size = config.image_size, config.image_size // config.semseg_stride
    rows = slice(window.top, window.top + window.height)
    cols = slice(window.left, window.left + window.width)
    nearest = cv2.INTER_NEAREST_EXACT  # pixel-centre sampling, so the 1/4 class map lines up
    rgb_out = cv2.resize(np.ascontiguousarray(rgb[rows, cols]), (size, size), interpolation=cv2.INTER_AREA)
    depth_out = cv2.resize(np.ascontiguousarray(depth_mm[rows, cols]), (size, size), interpolation=nearest)
    label_out = cv2.resize(
        np.ascontiguousarray(classes[rows, cols]), (label_size, label_size), interpolation=nearest
    )
    if window.flip:
        rgb_out, depth_out, label_out = rgb_out[:, ::-1], depth_out[:, ::-1], label_out[:, ::-1]
    depth = torch.from_numpy(depth_out.astype(np.float32))[None]
    valid = depth > 0
    return {
        "rgb": normalise_rgb(np.ascontiguousarray(rgb_out)),
        "depth": standardise_depth(depth, valid),
        "depth_valid": valid.to(torch.float32),
        "semseg": torch.from_numpy(label_out.astype(np.int64)),
    }


@dataclass(frozen=True)
class _RowGroup:
    partition: Partition
    location: ImageLocation
    scene_ids: tuple[str, ...]


class ScenePretrainData(IterableDataset[dict[str, torch.Tensor]]):
    """Aligned random crops of the lake's scenes, streamed (see the module doc).

    ``scene_ids`` restricts the scenes (pretrain on the training split's scenes only); ``epochs``
    passes over them (None: without end, the caller counts steps); ``seed`` fixes the order, the
    windows and the flips, given the number of workers.
    """

    def __init__(
        self,
        lake: Lake | Path | str,
        *,
        config: SceneCropConfig | None = None,
        scene_ids: Collection[str] | None = None,
        seed: int = 0,
        epochs: int | None = 1,
    ) -> None:
        super().__init__()
        self.lake_path = lake.path if isinstance(lake, Lake) else Lake(lake).path
        self.config = config or SceneCropConfig()
        self.seed = seed
        self.epochs = epochs
        wanted = set(scene_ids) if scene_ids is not None else None
        lake_ = Lake(self.lake_path)
        groups: list[_RowGroup] = []
        for part in lake_.partitions("scene_images"):
            by_group: dict[ImageLocation, list[str]] = {}
            for scene_id, loc in index_images(lake_.files("scene_images", partitions={part})).items():
                if wanted is None or scene_id in wanted:
                    by_group.setdefault(loc, []).append(scene_id)
            groups.extend(_RowGroup(part, loc, tuple(sorted(ids))) for loc, ids in sorted(by_group.items()))
        if not groups:
            which = " of the given scenes" if wanted is not None else ""
            msg = f"{self.lake_path}: no scene images{which} to pretrain on; ingest logs with images first"
            raise LakeError(msg)
        self.row_groups = tuple(groups)
        # The snapshot is read here, in the parent: a DataLoader worker is forked, and delta-rs's
        # runtime does not survive a fork (a worker that opened the lake panicked), so the workers
        # read the segments files this snapshot names with plain Parquet reads.
        self.segment_files = {
            part: tuple(lake_.files("segments", partitions={part})) for part in {g.partition for g in groups}
        }

    @property
    def scene_count(self) -> int:
        """Scenes per epoch before skips (scenes lacking a modality)."""
        return sum(len(g.scene_ids) for g in self.row_groups)

    def epoch_order(self, epoch: int) -> list[_RowGroup]:
        """The row groups of an epoch: partitions in a seeded order, row groups shuffled within each
        (so that a worker needs the segments of one partition at a time)."""
        rng = np.random.default_rng([self.seed, epoch])
        by_part: dict[Partition, list[_RowGroup]] = {}
        for group in self.row_groups:
            by_part.setdefault(group.partition, []).append(group)
        parts = sorted(by_part)
        order: list[_RowGroup] = []
        for i in rng.permutation(len(parts)):
            mine = by_part[parts[i]]
            order.extend(mine[j] for j in rng.permutation(len(mine)))
        return order

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        info = get_worker_info()
        worker, workers = (info.id, info.num_workers) if info is not None else (0, 1)
        segments: dict[Partition, dict[str, tuple[dict[int, int], dict[int, float]]]] = {}
        epoch = 0
        while self.epochs is None or epoch < self.epochs:
            rng = np.random.default_rng([self.seed, epoch, worker])
            for group in self.epoch_order(epoch)[worker::workers]:
                if group.partition not in segments:
                    if len(segments) >= _SEGMENT_CACHE:
                        segments.pop(next(iter(segments)))
                    files = self.segment_files[group.partition]
                    table = read_files(files, "segments", columns=SEGMENT_COLUMNS)
                    segments[group.partition] = segments_by_scene(table)
                yield from self._samples(group, segments[group.partition], rng)
            epoch += 1

    def _samples(
        self,
        group: _RowGroup,
        segments: dict[str, tuple[dict[int, int], dict[int, float]]],
        rng: np.random.Generator,
    ) -> Iterator[dict[str, torch.Tensor]]:
        locations = dict.fromkeys(group.scene_ids, group.location)
        scenes = list(iter_blobs(locations))
        for k in rng.permutation(len(scenes)):
            scene_id, blobs = scenes[k]
            obs = SceneObservation.from_blobs(scene_id, blobs, None, segments.get(scene_id, ({}, {})))
            if obs.rgb is None or obs.depth_mm is None or obs.instances is None:
                continue
            shape = obs.rgb.shape[:2]
            if obs.depth_mm.shape != shape or obs.instances.shape != shape:
                continue
            classes = obs.class_lut[obs.instances]
            window = crop_window(rng, shape[0], shape[1], self.config)
            yield crop_scene(obs.rgb, obs.depth_mm, classes, window, self.config)
