"""One unit of feature work: a batch of picks of one partition, computed and written in one process.

A task carries everything small (pick rows, intrinsics, segments, where the images lie) so that a
worker process opens only the row groups of ``scene_images`` that hold its scenes. Scenes are decoded
one at a time, so a worker holds one scene's images at once.
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from pickeval.features import registry
from pickeval.features.crop_table import MODALITIES, CropRow, crop_rows, crops_table
from pickeval.features.crops import CROP_SET_VERSION
from pickeval.features.expert import FeatureRow, features_table, pick_features
from pickeval.features.scene import Pick, SceneContext, SceneObservation
from pickeval.lake.images import ImageLocation, iter_blobs
from pickeval.lake.parquet import WriteLayout
from pickeval.lake.transaction import write_new_file

if TYPE_CHECKING:
    from pathlib import Path

    import pyarrow as pa

    from pickeval.features.config import FeatureConfig
    from pickeval.lake.layout import Partition
    from pickeval.schemas.camera import Intrinsics

NAN = float("nan")


@dataclass(frozen=True)
class Task:
    lake: Path
    partition: Partition
    picks: list[Pick]
    intrinsics: dict[str, Intrinsics | None]  # scene_id -> intrinsics; a missing key: no scenes row
    segments: dict[str, tuple[dict[int, int], dict[int, float]]]
    images: dict[str, ImageLocation]
    want_features: frozenset[str]
    want_crops: dict[str, tuple[str, ...]]  # pick_id -> crop variants to compute
    config: FeatureConfig


@dataclass
class TaskResult:
    features: int = 0
    crops: int = 0
    feature_reasons: Counter[str] = field(default_factory=Counter)
    crop_reasons: Counter[str] = field(default_factory=Counter)
    files: list[Path] = field(default_factory=list)

    def add(self, other: TaskResult) -> None:
        self.features += other.features
        self.crops += other.crops
        self.feature_reasons.update(other.feature_reasons)
        self.crop_reasons.update(other.crop_reasons)
        self.files += other.files


def pick_from_row(row: dict[str, Any]) -> Pick:
    """A ``Pick`` from a ``picks`` row; nulls become NaN or empty geometry."""

    def num(name: str) -> float:
        value = row.get(name)
        return NAN if value is None else float(value)

    cup_x = np.asarray(row.get("cup_x") or [], dtype=np.float64)
    cup_y = np.asarray(row.get("cup_y") or [], dtype=np.float64)
    return Pick(
        pick_id=str(row["pick_id"]),
        scene_id=str(row["scene_id"]),
        target_instance_id=int(row.get("target_instance_id") or 0),
        pixel_u=num("pixel_u"),
        pixel_v=num("pixel_v"),
        z=num("z"),
        approach=(num("approach_x"), num("approach_y"), num("approach_z")),
        wrist_rotation=num("wrist_rotation"),
        cup_mask=int(row.get("cup_mask") or 0),
        # The lake's cup_count counts the activated cups; the gripper's cups are its logged positions.
        gripper_cups=min(len(cup_x), len(cup_y)),
        cup_x=cup_x,
        cup_y=cup_y,
        cup_radius=num("cup_radius"),
        score=num("score"),
        source_id=str(row.get("source_id") or ""),
    )


def batch_digest(pick_ids: list[str]) -> str:
    """Deterministic file name part of a batch: rerunning the same batch overwrites, never duplicates."""
    return hashlib.blake2b("\n".join(sorted(pick_ids)).encode(), digest_size=8).hexdigest()


def _with_params(table: pa.Table, key: bytes, params: dict[str, Any]) -> pa.Table:
    """``table`` with the settings it was computed with in its file metadata."""
    meta = dict(table.schema.metadata or {})
    meta[key] = json.dumps(params, sort_keys=True).encode()
    return table.replace_schema_metadata(meta)


def _error_reason(err: Exception) -> str:
    return f"error:{type(err).__name__}"


def _guarded_features(
    pick: Pick,
    obs: SceneObservation | None,
    ctx: SceneContext | None,
    config: FeatureConfig,
    failed: str | None,
) -> FeatureRow:
    if failed is None:
        try:
            return pick_features(pick, obs, ctx, config)
        except Exception as err:
            failed = _error_reason(err)
    row = FeatureRow(pick)
    row.fail(failed)
    return row


def _guarded_crops(
    pick: Pick,
    obs: SceneObservation | None,
    ctx: SceneContext | None,
    variants: tuple[str, ...],
    config: FeatureConfig,
    failed: str | None,
) -> list[CropRow]:
    if failed is None:
        try:
            return crop_rows(pick, obs, ctx, variants, config)
        except Exception as err:
            failed = _error_reason(err)
    nan = float("nan")
    return [CropRow(pick.pick_id, pick.scene_id, v, None, {}, nan, failed, pick.source_id) for v in variants]


FEATURE_LAYOUT = WriteLayout()


def crop_layout(config: FeatureConfig) -> WriteLayout:
    # Blobs are compressed already; small row groups let a loader fetch a few crops at a time.
    return WriteLayout(row_group_size=config.crop_row_group_rows, compression="none", blob_columns=MODALITIES)


def run_task(task: Task) -> TaskResult:
    """Compute and write the task's features and crops; returns what was written."""
    config = task.config
    # Expert features never look at colour: a features-only task skips reading and decoding RGB.
    columns = ("rgb", "depth", "instances") if task.want_crops else ("depth", "instances")
    by_scene: dict[str, list[Pick]] = {}
    for pick in task.picks:
        by_scene.setdefault(pick.scene_id, []).append(pick)
    feature_rows: list[FeatureRow] = []
    crops: list[CropRow] = []

    def compute(picks: list[Pick], obs: SceneObservation | None) -> None:
        # A scene or pick that breaks the computation in an unforeseen way gets NaN features and an
        # "error:<exception>" reason: one bad input must not stop the run over a whole lake.
        ctx: SceneContext | None = None
        failed: str | None = None
        try:
            ctx = SceneContext.from_observation(obs, config) if obs is not None else None
        except Exception as err:
            failed = _error_reason(err)
        for pick in picks:
            if pick.pick_id in task.want_features:
                feature_rows.append(_guarded_features(pick, obs, ctx, config, failed))
            variants = task.want_crops.get(pick.pick_id)
            if variants:
                crops.extend(_guarded_crops(pick, obs, ctx, variants, config, failed))

    for scene_id, picks in by_scene.items():
        if scene_id not in task.intrinsics:
            compute(picks, None)  # no scenes row: "missing_scene"
        elif scene_id not in task.images:
            # A scenes row without images (the ingest quarantined them): what the segments say remains.
            segments = task.segments.get(scene_id, ({}, {}))
            compute(picks, SceneObservation.from_blobs(scene_id, {}, task.intrinsics[scene_id], segments))
    located = {s: loc for s, loc in task.images.items() if s in task.intrinsics and s in by_scene}
    found = set()
    for scene_id, blobs in iter_blobs(located, columns=columns):
        found.add(scene_id)
        segments = task.segments.get(scene_id, ({}, {}))
        compute(
            by_scene[scene_id],
            SceneObservation.from_blobs(scene_id, blobs, task.intrinsics[scene_id], segments),
        )
    for scene_id in located.keys() - found:  # the index pointed at a row group that no longer holds it
        compute(by_scene[scene_id], None)

    result = TaskResult()
    part = task.partition
    if feature_rows:
        table = _with_params(
            features_table(feature_rows), b"pickeval.feature_params", config.feature_params()
        )
        digest = batch_digest([r.pick.pick_id for r in feature_rows])
        stem = registry.feature_file_name(digest).removesuffix(".parquet")
        path = write_new_file(task.lake, "features", part, stem, table, FEATURE_LAYOUT)
        result.features = len(feature_rows)
        result.feature_reasons.update(
            reason for r in feature_rows for reason in (r.nan_reason or "").split(";") if reason
        )
        result.files.append(path)
    if crops:
        table = _with_params(crops_table(crops, config), b"pickeval.crop_params", config.crop_params())
        digest = batch_digest([f"{r.pick_id}/{r.variant}" for r in crops])
        stem = f"part-c{CROP_SET_VERSION}-s{config.crop_size}-p{config.padding_px}-{digest}"
        path = write_new_file(task.lake, "crops", part, stem, table, crop_layout(config))
        result.crops = len(crops)
        result.crop_reasons.update(reason for r in crops for reason in (r.reason or "").split(";") if reason)
        result.files.append(path)
    return result
