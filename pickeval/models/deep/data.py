"""Streaming finetuning data: the picks of a split role, their crops and pick features, as batches.

Two sources of crops, one window geometry (:mod:`pickeval.features.crops`):

- the ``crops`` table (validation, test, prediction, and training without augmentation): its files
  are read a row group (a few crops) at a time, so memory stays bounded whatever the lake's size;
- native scene images (training with augmentation): the scenes of the picks are read a few at a
  time and every pick gets a fresh window from the features layer's augmentation
  (:func:`pickeval.features.augment.augmented_crops`: shift up to +-25 px, extra padding up to
  150 px in steps of 50, the target kept in view, one window for every modality).

Which crops rows: `CropSelection` (variant, size, padding, pick image); the files' recorded crop
settings must match, and `crop_files` refuses clearly when the lake holds none that do. The set of
picks is always the picks with a usable crops row, so training with and without augmentation sees the
same picks.

Order is deterministic for a seed and an epoch: files (or scenes) are shuffled by
``(seed, epoch)``, each DataLoader worker takes every n-th one, and a bounded shuffle buffer mixes
them; augmentation draws from a generator seeded by ``(seed, epoch, scene)``. A resumed run replays
the epoch's first batches without training on them and so continues exactly where it stopped.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import torch
from torch.utils.data import DataLoader, IterableDataset, get_worker_info

from pickeval.errors import ModelError
from pickeval.features.augment import augmented_crops
from pickeval.features.config import FeatureConfig
from pickeval.features.crop_table import LOCAL, NATIVE, decode_crop_row, native_sample
from pickeval.features.crops import (
    CROP_SET_VERSION,
    CropSet,
    NativeSample,
    inside_mask,
    make_crops,
    native_window,
)
from pickeval.features.depth import depth_to_mm
from pickeval.features.scene import SceneObservation
from pickeval.features.tasks import pick_from_row
from pickeval.lake import Lake
from pickeval.lake.parquet import open_file, read_row_groups
from pickeval.models.contract import check_inputs, pick_sources
from pickeval.models.deep.config import CROP_COLUMN
from pickeval.models.deep.inputs import crop_arrays, native_input
from pickeval.schemas.camera import Intrinsics

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator, Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from pickeval.features.scene import Pick
    from pickeval.lake.images import SceneImageIndex
    from pickeval.models.deep.config import FinetuneSettings

__all__ = [
    "CropSelection",
    "PickBatch",
    "PickStream",
    "crop_files",
    "loader",
    "selections",
    "usable_for",
    "usable_picks",
]

CROP_PARAMS_KEY = b"pickeval.crop_params"
SHUFFLE_BUFFER = 256
SCENES_PER_READ = 8
AUG_PICK_COLUMNS: tuple[str, ...] = (
    "target_instance_id",
    "pixel_u",
    "pixel_v",
    "cup_x",
    "cup_y",
    "cup_radius",
)


@dataclass(frozen=True)
class CropSelection:
    """Which rows of the ``crops`` table a model reads."""

    variant: str
    crop_size: int
    padding_px: int
    pick_image_cups: bool

    @classmethod
    def of(cls, settings: FinetuneSettings) -> CropSelection:
        padding = settings.padding_px if settings.variant == LOCAL else 0
        return cls(settings.variant, settings.crop_size, padding, settings.pick_image == "cups")

    @classmethod
    def native_of(cls, settings: FinetuneSettings) -> CropSelection:
        """The native-view rows beside the main ones (same crop size: the native view's side)."""
        return cls(NATIVE, settings.crop_size, 0, settings.pick_image == "cups")

    def describe(self) -> str:
        image = "cup-footprint" if self.pick_image_cups else "square"
        where = {LOCAL: f"padding {self.padding_px} px", NATIVE: "native view"}.get(
            self.variant, "global view"
        )
        return f"{self.variant} crops of {self.crop_size} px, {where}, {image} pick image"

    def features_command(self) -> str:
        options = [f"crop_size = {self.crop_size}"]
        if self.variant == LOCAL:
            options.append(f"padding_px = {self.padding_px}")
        else:
            options.append(f"{self.variant}_view = true")
        if self.pick_image_cups:
            options.append("pick_image_cups = true")
        return f"`pickeval features` with a features config of {', '.join(options)}"


def selections(settings: FinetuneSettings) -> list[tuple[CropSelection, tuple[str, ...]]]:
    """The crops rows a model of ``settings`` reads, each with the modalities taken from them: the main
    variant's, and the native view's when ``native`` is a modality."""
    main = tuple(m for m in settings.modalities if m != "native")
    out = [(CropSelection.of(settings), main)]
    if "native" in settings.modalities:
        out.append((CropSelection.native_of(settings), ("native",)))
    return out


def _params(path: Path) -> dict[str, Any]:
    raw = (open_file(path).schema_arrow.metadata or {}).get(CROP_PARAMS_KEY)
    return dict(json.loads(raw)) if raw else {}


def crop_files(lake: Lake, selection: CropSelection) -> list[Path]:
    """The crops files of ``lake`` cut with ``selection``'s settings; `ModelError` when none are."""
    found: list[Path] = []
    for path in lake.files("crops"):
        params = _params(path)
        if params.get("crop_size") != selection.crop_size:
            continue
        if selection.variant == LOCAL and params.get("padding_px") != selection.padding_px:
            continue
        if selection.variant != LOCAL and not params.get(f"{selection.variant}_view"):
            continue
        if bool(params.get("pick_image_cups")) != selection.pick_image_cups:
            continue
        found.append(path)
    if not found:
        msg = (
            f"{lake.path}: the crops table holds no {selection.describe()} (crop set v{CROP_SET_VERSION}); "
            f"compute them with {selection.features_command()}, or choose crop settings the lake has"
        )
        raise ModelError(msg)
    return found


KEY_READ = ("pick_id", "scene_id", "crop_set_version", "variant", "crop_size", "padding_px", "window_side")


def _row_matches(row: dict[str, Any], selection: CropSelection) -> bool:
    return bool(
        row["crop_set_version"] == CROP_SET_VERSION
        and row["variant"] == selection.variant
        and row["crop_size"] == selection.crop_size
        and row["padding_px"] == selection.padding_px
    )


def usable_picks(lake: Lake, selection: CropSelection, modalities: Sequence[str]) -> dict[str, str]:
    """Pick id -> scene id of the picks with a current crops row (cut from the source the lake holds
    now) holding every image of ``modalities``.

    Read from the key columns and ``crop_reason`` alone (no blob is read): a row has its semantic
    and pick-location images whenever it has a window, and lacks RGB or depth exactly when its
    reason says ``missing_rgb`` or ``missing_depth``."""
    check_inputs("crops", [CROP_COLUMN[m] for m in modalities])
    lacking = sorted({f"missing_{CROP_COLUMN[m]}" for m in modalities if CROP_COLUMN[m] in ("rgb", "depth")})
    sources = pick_sources(lake)
    out: dict[str, str] = {}
    for path in crop_files(lake, selection):
        pf = open_file(path)
        extra = ["crop_reason", *(["source_id"] if "source_id" in pf.schema_arrow.names else [])]
        rows = read_row_groups(pf, path, range(pf.num_row_groups), [*KEY_READ, *extra]).to_pylist()
        for row in rows:
            reasons = (row["crop_reason"] or "").split(";")
            if row["window_side"] is None or any(r in reasons for r in lacking):
                continue
            cut_from = row.get("source_id")
            if cut_from is not None and sources.get(row["pick_id"], cut_from) != cut_from:
                continue  # cut from a source since re-ingested with other content: stale until `features`
            if _row_matches(row, selection):
                out.setdefault(row["pick_id"], row["scene_id"])
    return out


def usable_for(lake: Lake, settings: FinetuneSettings) -> dict[str, str]:
    """Pick id -> scene id of the picks with every crops row a model of ``settings`` reads."""
    found = [usable_picks(lake, selection, modalities) for selection, modalities in selections(settings)]
    return {p: s for p, s in found[0].items() if all(p in other for other in found[1:])}


@dataclass
class PickBatch:
    """A batch: visual inputs by modality, pick features, labels, and each sample's index."""

    images: dict[str, torch.Tensor]
    features: torch.Tensor
    labels: torch.Tensor
    index: torch.Tensor

    def to(self, device: torch.device) -> PickBatch:
        return PickBatch(
            {k: v.to(device, non_blocking=True) for k, v in self.images.items()},
            self.features.to(device, non_blocking=True),
            self.labels.to(device, non_blocking=True),
            self.index.to(device, non_blocking=True),
        )


Sample = tuple[dict[str, "NDArray[np.generic]"], int]


def collate(samples: list[Sample], features: NDArray[np.float32], labels: NDArray[np.float32]) -> PickBatch:
    names = samples[0][0].keys()
    index = np.array([i for _, i in samples], np.int64)
    return PickBatch(
        {n: torch.from_numpy(np.stack([s[0][n] for s in samples])) for n in names},
        torch.from_numpy(features[index]),
        torch.from_numpy(labels[index]),
        torch.from_numpy(index),
    )


class PickStream(IterableDataset[PickBatch]):
    """Batches of the picks ``pick_ids`` (every one usable, see `usable_picks`), in a deterministic
    order for ``(seed, epoch)``; ``train`` shuffles (and augments when the settings say so)."""

    def __init__(
        self,
        lake_path: Path,
        pick_ids: Sequence[str],
        scene_of: dict[str, str],
        features: NDArray[np.float32],
        labels: NDArray[np.float32],
        settings: FinetuneSettings,
        *,
        train: bool,
        seed: int,
        epoch: int = 0,
        as_of: int | None = None,
    ) -> None:
        self.lake_path = lake_path
        self.as_of = as_of  # the lake version read (workers open the lake again)
        self.pick_ids = list(pick_ids)
        self.scene_of = scene_of
        self.features = features
        self.labels = labels
        self.settings = settings
        self.selection = CropSelection.of(settings)
        self.train = train
        self.augment = train and settings.augment
        self.seed = seed
        self.epoch = epoch
        self.index = {p: i for i, p in enumerate(self.pick_ids)}

    def batches_per_epoch(self) -> int:
        return -(-len(self.pick_ids) // self.settings.batch_size)

    def _rng(self, *key: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, self.epoch, *key])

    def _row_group_chunks(self, scenes: list[str], images: SceneImageIndex) -> list[list[str]]:
        """The scenes in chunks of one scene-images row group each (one read decodes only scenes it
        needs; scattered scenes read a row group of 8 for each): the chunks shuffled, and the scenes
        within each (training), then sharded among the workers chunk by chunk."""
        groups: dict[tuple[Path, int] | None, list[str]] = {}
        for scene_id in scenes:
            groups.setdefault(images.location(scene_id), []).append(scene_id)
        chunks = [
            g[k : k + SCENES_PER_READ] for g in groups.values() for k in range(0, len(g), SCENES_PER_READ)
        ]
        if self.train:
            rng = self._rng(3)
            chunks = [[c[k] for k in rng.permutation(len(c))] for c in chunks]
        return self._shard(chunks)

    def _shard(self, items: list[Any]) -> list[Any]:
        info = get_worker_info()
        if self.train:
            items = [items[k] for k in self._rng(0).permutation(len(items))]
        return items if info is None else items[info.id :: info.num_workers]

    def __iter__(self) -> Iterator[PickBatch]:
        samples = self._augmented() if self.augment else self._from_table()
        if self.train:
            samples = self._shuffled(samples)
        batch: list[Sample] = []
        for sample in samples:
            batch.append(sample)
            if len(batch) == self.settings.batch_size:
                yield collate(batch, self.features, self.labels)
                batch = []
        if batch:
            yield collate(batch, self.features, self.labels)

    def _shuffled(self, samples: Iterator[Sample]) -> Iterator[Sample]:
        info = get_worker_info()
        rng = self._rng(1, info.id if info is not None else 0)
        buffer: list[Sample] = []
        for sample in samples:
            if len(buffer) < SHUFFLE_BUFFER:
                buffer.append(sample)
                continue
            k = int(rng.integers(len(buffer)))
            yield buffer[k]
            buffer[k] = sample
        for k in rng.permutation(len(buffer)):
            yield buffer[k]

    # --- the crops table ----------------------------------------------------------------------------
    def _from_table(self) -> Iterator[Sample]:
        lake = Lake(self.lake_path, as_of=self.as_of)
        (main, modalities), *beside = selections(self.settings)
        blobs = sorted({CROP_COLUMN[m] for m in modalities} | {"semantic", "pick_location"})
        columns = [*KEY_READ, "window_x0", "window_y0", *blobs]
        natives = (
            NativeRows(lake, beside[0][0], self.index.keys(), fast=self.settings.fast_data)
            if beside
            else None
        )
        seen: set[str] = set()
        for path in self._shard(crop_files(lake, main)):
            pf = open_file(path)
            for group in range(pf.num_row_groups):
                rows = read_row_groups(pf, path, [group], columns)
                ids = rows.column("pick_id").to_pylist()
                if not any(p in self.index for p in ids):
                    continue
                for row in rows.to_pylist():
                    pid = row["pick_id"]
                    if pid not in self.index or pid in seen or not _row_matches(row, main):
                        continue
                    crops = decode_crop_row(row)
                    native = natives.input(pid, self.scene_of[pid]) if natives is not None else None
                    arrays = None if crops is None else self._arrays(crops, native)
                    if arrays is not None:
                        seen.add(pid)
                        yield arrays, self.index[pid]

    def _arrays(
        self, crops: CropSet, native: NDArray[np.float32] | None = None
    ) -> dict[str, NDArray[np.generic]] | None:
        """The inputs in the config's modality order; ``None`` when one is missing."""
        modalities = self.settings.modalities
        main = crop_arrays(
            crops,
            [m for m in modalities if m != "native"],
            image_size=self.settings.image_size,
            fast=self.settings.fast_data,
        )
        if main is None or ("native" in modalities and native is None):
            return None
        return {m: native if m == "native" else main[m] for m in modalities}  # type: ignore[misc]

    # --- native scenes, augmented -------------------------------------------------------------------
    def _augmented(self) -> Iterator[Sample]:
        lake = Lake(self.lake_path, as_of=self.as_of)
        by_scene: dict[str, list[str]] = {}
        for pid in self.pick_ids:
            by_scene.setdefault(self.scene_of[pid], []).append(pid)
        images = lake.scene_images()
        if self.settings.fast_data:
            chunks = self._row_group_chunks(sorted(by_scene), images)
        else:
            scattered = self._shard(sorted(by_scene))
            chunks = [scattered[k : k + SCENES_PER_READ] for k in range(0, len(scattered), SCENES_PER_READ)]
        scenes = [s for chunk in chunks for s in chunk]
        if not scenes:
            return
        wanted = {p for s in scenes for p in by_scene[s]}
        picks = _picks(lake, wanted)
        intrinsics, segments = _scene_facts(lake, set(scenes))
        feature_config = FeatureConfig(crop_size=self.settings.crop_size)
        for chunk in chunks:
            loaded = images.load(chunk)
            for scene_id in chunk:
                scene = loaded.get(scene_id)
                if scene is None or scene.instances is None:
                    continue
                obs = SceneObservation(
                    scene_id=scene_id,
                    intrinsics=intrinsics.get(scene_id),
                    rgb=scene.rgb,
                    depth_mm=depth_to_mm(scene.depth) if scene.depth is not None else None,
                    instances=scene.instances,
                    segment_class=segments.get(scene_id, {}),
                )
                rng = self._rng(2, abs(hash_scene(scene_id)))
                for pid in by_scene[scene_id]:
                    sample = native_sample(picks[pid], obs)  # the target located without the floor
                    if isinstance(sample, str):
                        continue
                    crops = augmented_crops(
                        sample,
                        rng,
                        crop_size=self.settings.crop_size,
                        padding_px=self.selection.padding_px,
                        pick_square_px=feature_config.pick_square_px,
                        draw_cups=self.selection.pick_image_cups,
                    )
                    native = None
                    if "native" in self.settings.modalities:  # never shifted: the pick's own pixels
                        native = cut_native(sample, self.settings.crop_size, fast=self.settings.fast_data)
                    arrays = self._arrays(crops, native)
                    if arrays is not None:
                        yield arrays, self.index[pid]


def cut_native(sample: NativeSample, size: int, *, fast: bool = False) -> NDArray[np.float32] | None:
    """The ``native`` input of a pick cut from its scene: as the crops table's native row holds it."""
    window = native_window(sample.pick_uv, size)
    crops = make_crops(sample, window, size, pick_square_px=1, draw_cups=False)
    height, width = sample.instances.shape
    return native_input(crops, inside_mask(window, size, width, height), fast=fast)


class NativeRows:
    """The native-view inputs of some picks, read by pick from the row group that holds its row (an
    index built from the key columns), so a native row need not lie in the file of its local row (a
    lake that gained the native view later). The last row group read is kept: rows cut together lie
    together."""

    COLUMNS = (*KEY_READ, "window_x0", "window_y0", "rgb", "semantic", "pick_location")

    def __init__(
        self, lake: Lake, selection: CropSelection, wanted: Iterable[str], *, fast: bool = False
    ) -> None:
        self.selection = selection
        self.fast = fast
        wanted = set(wanted)
        self.where: dict[str, tuple[Path, int]] = {}
        for path in crop_files(lake, selection):
            pf = open_file(path)
            sizes = [pf.metadata.row_group(g).num_rows for g in range(pf.num_row_groups)]
            keys = read_row_groups(pf, path, range(pf.num_row_groups), KEY_READ).to_pylist()
            for row, group in zip(keys, np.repeat(np.arange(len(sizes)), sizes).tolist(), strict=True):
                pid = row["pick_id"]
                if pid in wanted and row["window_side"] is not None and _row_matches(row, selection):
                    self.where.setdefault(pid, (path, int(group)))
        self.sizes = _scene_sizes(lake)
        self._held: tuple[Path, int] | None = None
        self._rows: dict[str, dict[str, Any]] = {}

    def input(self, pick_id: str, scene_id: str) -> NDArray[np.float32] | None:
        at = self.where.get(pick_id)
        if at is None or scene_id not in self.sizes:
            return None
        if at != self._held:
            path, group = at
            rows = read_row_groups(open_file(path), path, [group], self.COLUMNS).to_pylist()
            self._rows = {r["pick_id"]: r for r in rows if _row_matches(r, self.selection)}
            self._held = at
        crops = decode_crop_row(self._rows[pick_id])
        if crops is None:
            return None
        width, height = self.sizes[scene_id]
        return native_input(
            crops, inside_mask(crops.window, self.selection.crop_size, width, height), fast=self.fast
        )


def _scene_sizes(lake: Lake) -> dict[str, tuple[int, int]]:
    """Scene id -> the camera image's (width, height)."""
    table = lake.table("scenes", columns=["scene_id", "width", "height"])
    return {
        s: (int(w), int(h))
        for s, w, h in zip(
            *(table.column(c).to_pylist() for c in ("scene_id", "width", "height")), strict=True
        )
        if w and h
    }


def hash_scene(scene_id: str) -> int:
    """A stable integer of a scene id (Python's ``hash`` of a str changes between processes)."""
    import hashlib

    return int.from_bytes(hashlib.blake2b(scene_id.encode(), digest_size=6).digest(), "little")


def _picks(lake: Lake, pick_ids: set[str]) -> dict[str, Pick]:
    import pyarrow.compute as pc

    columns = check_inputs("picks", AUG_PICK_COLUMNS) + check_inputs(
        "picks", ("x", "y", "z", "approach_x", "approach_y", "approach_z", "wrist_rotation", "cup_mask")
    )
    rows = lake.table("picks", columns=["pick_id", "scene_id", *columns])
    rows = rows.filter(pc.is_in(rows["pick_id"], pa.array(sorted(pick_ids), pa.string())))
    return {str(r["pick_id"]): pick_from_row(r) for r in rows.to_pylist()}


def _scene_facts(
    lake: Lake, scene_ids: set[str]
) -> tuple[dict[str, Intrinsics | None], dict[str, dict[int, int]]]:
    intrinsics: dict[str, Intrinsics | None] = {}
    scenes = lake.table("scenes", columns=["scene_id", "fx", "fy", "cx", "cy", "width", "height"])
    for row in scenes.to_pylist():
        if row["scene_id"] not in scene_ids:
            continue
        values = [row[k] for k in ("fx", "fy", "cx", "cy")]
        ok = all(v is not None for v in values) and values[0] > 0 and values[1] > 0
        intrinsics[row["scene_id"]] = (
            Intrinsics(
                float(values[0]),
                float(values[1]),
                float(values[2]),
                float(values[3]),
                int(row["width"] or 0),
                int(row["height"] or 0),
            )
            if ok
            else None
        )
    segments: dict[str, dict[int, int]] = {}
    table = lake.table("segments", columns=["scene_id", "instance_id", "semantic_class"])
    for scene_id, instance_id, cls in zip(
        *(table.column(c).to_pylist() for c in table.column_names), strict=True
    ):
        if scene_id in scene_ids and instance_id is not None and cls is not None:
            segments.setdefault(scene_id, {})[int(instance_id)] = int(cls)
    return intrinsics, segments


def loader(stream: PickStream, *, workers: int) -> DataLoader[PickBatch]:
    """A DataLoader over ``stream`` (batches are made in the workers), with at most one worker process
    per core of this machine, whatever a config (or a checkpoint's) asks."""
    workers = min(workers, os.cpu_count() or 1)
    return DataLoader(
        stream,
        batch_size=None,
        num_workers=workers,
        persistent_workers=False,
        multiprocessing_context="forkserver" if workers else None,
    )
