"""``pickeval features``: compute what is missing for every picks partition of a lake.

Incremental: a pick is computed only when the ``features`` table has no row for it with the current
``FEATURE_SET_VERSION`` (crops: no row of the variant with the current ``CROP_SET_VERSION``,
``crop_size`` and ``padding_px``) computed from the pick's current source. First, rows whose pick is
gone or whose source was replaced by a changed one are removed (:mod:`pickeval.features.prune`), so
they are recomputed or, for a pick that no longer exists, simply gone. Changing another setting of
:class:`FeatureConfig` does not recompute existing rows; ``force`` (``pickeval features --force``)
recomputes every row of the current settings, leaving rows of other settings as they are.
"""

from __future__ import annotations

import contextlib
import datetime
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import pyarrow as pa

from pickeval.engine import NULL_PROGRESS, Engine, Progress
from pickeval.engine import run as run_tasks
from pickeval.errors import LakeError
from pickeval.features import registry
from pickeval.features.crop_table import KEY_COLUMNS, crop_key, wanted_variants
from pickeval.features.crops import CROP_SET_VERSION
from pickeval.features.prune import FileRows, PruneCounts, remove_stale, scan_partition
from pickeval.features.tasks import FEATURE_LAYOUT, Task, TaskResult, crop_layout, pick_from_row, run_task
from pickeval.lake import storage
from pickeval.lake.images import ImageLocation, index_images
from pickeval.lake.layout import Partition
from pickeval.lake.store import Lake
from pickeval.schemas.camera import Intrinsics
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from pickeval.features.config import FeatureConfig
    from pickeval.features.scene import Pick


PICK_COLUMNS: tuple[str, ...] = (
    "pick_id",
    "scene_id",
    "target_instance_id",
    "pixel_u",
    "pixel_v",
    "z",
    "approach_x",
    "approach_y",
    "approach_z",
    "wrist_rotation",
    "cup_mask",
    "score",
    "cup_x",
    "cup_y",
    "cup_radius",
    "source_id",
)
SCENE_COLUMNS: tuple[str, ...] = ("scene_id", "fx", "fy", "cx", "cy", "width", "height")
SEGMENT_COLUMNS: tuple[str, ...] = ("scene_id", "instance_id", "semantic_class", "confidence")


@dataclass
class FeatureRunReport(Tabular):
    """What a run found and did."""

    partitions: int = 0
    picks: int = 0
    features_up_to_date: int = 0
    crops_up_to_date: int = 0
    result: TaskResult = field(default_factory=TaskResult)
    seconds: float = 0.0
    removed: dict[str, PruneCounts] = field(default_factory=dict)  # per table, rows removed before

    def to_arrow(self) -> pa.Table:
        """One row: what the run computed, what was up to date, files written, seconds."""
        res = self.result
        return pa.Table.from_pylist(
            [
                {
                    "partitions": self.partitions,
                    "picks": self.picks,
                    "features_computed": res.features,
                    "features_up_to_date": self.features_up_to_date,
                    "crops_computed": res.crops,
                    "crops_up_to_date": self.crops_up_to_date,
                    "files_written": len(res.files),
                    "stale_rows_removed": sum(c.rows for c in self.removed.values()),
                    "seconds": self.seconds,
                }
            ]
        )

    def lines(self) -> list[str]:
        res = self.result
        rate = (res.features + res.crops) / self.seconds if self.seconds > 0 else 0.0
        out = [
            f"partitions: {self.partitions}, picks: {self.picks}",
            f"features: {res.features} computed, {self.features_up_to_date} up to date "
            f"(feature set v{registry.FEATURE_SET_VERSION})",
            f"crops: {res.crops} computed, {self.crops_up_to_date} up to date (crop set v{CROP_SET_VERSION})",
            f"files written: {len(res.files)}, {self.seconds:.1f} s ({rate:.0f} rows/s)",
        ]
        for table, counts in self.removed.items():
            if counts.rows:
                out.append(
                    f"{table}: {counts.rows} stale rows removed (picks gone, re-ingested or forced; "
                    f"{counts.files_rewritten} files rewritten, {counts.files_removed} deleted)"
                )
        for title, reasons in (("features", res.feature_reasons), ("crops", res.crop_reasons)):
            if reasons:
                items = ", ".join(f"{k} {v}" for k, v in sorted(reasons.items()))
                out.append(f"{title} with NaN or null values: {items}")
        return out


def _intrinsics(row: dict[str, object]) -> Intrinsics | None:
    values = [row.get(k) for k in ("fx", "fy", "cx", "cy")]
    if any(v is None for v in values):
        return None
    fx, fy, cx, cy = (float(v) for v in values)  # type: ignore[arg-type]
    if fx <= 0 or fy <= 0:
        return None
    width, height = row.get("width"), row.get("height")
    return Intrinsics(fx, fy, cx, cy, int(width or 0), int(height or 0))  # type: ignore[call-overload]


def segments_by_scene(table: pa.Table) -> dict[str, tuple[dict[int, int], dict[int, float]]]:
    """Per scene, each instance's semantic class and confidence, from rows of ``SEGMENT_COLUMNS``."""
    out: dict[str, tuple[dict[int, int], dict[int, float]]] = {}
    data = table.to_pydict()
    for scene_id, instance_id, cls, conf in zip(*(data[c] for c in SEGMENT_COLUMNS), strict=True):
        classes, confidences = out.setdefault(scene_id, ({}, {}))
        if instance_id is None or cls is None:
            continue
        classes[int(instance_id)] = int(cls)
        confidences[int(instance_id)] = float("nan") if conf is None else float(conf)
    return out


@dataclass
class _SceneSources:
    """Scenes rows, segments and image locations of the scenes of one partition."""

    intrinsics: dict[str, Intrinsics | None] = field(default_factory=dict)
    segments: dict[str, tuple[dict[int, int], dict[int, float]]] = field(default_factory=dict)
    images: dict[str, ImageLocation] = field(default_factory=dict)

    def covers(self, scene_ids: set[str]) -> bool:
        return scene_ids <= (self.intrinsics.keys() & self.images.keys())

    def merged(self, other: _SceneSources) -> _SceneSources:
        """These sources, completed by ``other`` where they lack a scene."""
        return _SceneSources(
            {**other.intrinsics, **self.intrinsics},
            {**other.segments, **self.segments},
            {**other.images, **self.images},
        )


class _SceneReader:
    """Reads the scene tables of a partition, and of the days before and after it when a pick's scene
    was captured on another day (a pick just after midnight). Keeps the last few days read."""

    def __init__(self, lake: Lake) -> None:
        self.lake = lake
        self.cache: dict[Partition, _SceneSources] = {}

    def _read(self, part: Partition) -> _SceneSources:
        if part not in self.cache:
            if len(self.cache) >= _CACHED_DAYS:
                self.cache.pop(next(iter(self.cache)))
            lake, only = self.lake, {part}
            src = _SceneSources()
            for row in lake.table("scenes", columns=SCENE_COLUMNS, partitions=only).to_pylist():
                src.intrinsics.setdefault(row["scene_id"], _intrinsics(row))
            src.segments = segments_by_scene(lake.table("segments", columns=SEGMENT_COLUMNS, partitions=only))
            src.images = index_images(lake.files("scene_images", partitions=only))
            self.cache[part] = src
        return self.cache[part]

    def sources(self, part: Partition, scene_ids: set[str]) -> _SceneSources:
        src = self._read(part)
        if src.covers(scene_ids):
            return src
        for day in _neighbour_days(part):
            if storage.is_dir(day.path(self.lake.path, "scenes")):
                src = src.merged(self._read(day))
        return src


_CACHED_DAYS = 4


def _neighbour_days(part: Partition) -> list[Partition]:
    """The partitions of the same cell one day before and after; none for a date that is not ISO."""
    try:
        day = datetime.date.fromisoformat(part.date)
    except ValueError:
        return []
    one = datetime.timedelta(days=1)
    return [Partition(part.cell_id, (day + d).isoformat()) for d in (-one, one)]


FEATURE_KEY_COLUMNS: tuple[str, ...] = ("pick_id", "feature_set_version")
APP_ID = "pickeval features"
"""The application id of the feature runs' commits in the Delta logs."""


def _scan(
    lake: Lake, part: Partition, picks: dict[str, str], config: FeatureConfig, *, force: bool
) -> dict[str, list[FileRows]]:
    """The rows of ``features`` and ``crops`` of a partition, stale ones marked (see
    :mod:`pickeval.features.prune`); with ``force`` the rows of the current settings are stale too."""
    keys = {crop_key(v, config) for v in wanted_variants(config)}
    feature_drop = (lambda key: key[1] == registry.FEATURE_SET_VERSION) if force else None
    crop_drop = (lambda key: key[1:] in keys) if force else None
    return {
        "features": scan_partition(
            lake.files("features", partitions={part}), FEATURE_KEY_COLUMNS, picks, drop=feature_drop
        ),
        "crops": scan_partition(lake.files("crops", partitions={part}), KEY_COLUMNS, picks, drop=crop_drop),
    }


def _committed_picks(lake: Lake, part: Partition) -> list[Pick]:
    picks_table = lake.table("picks", columns=PICK_COLUMNS, partitions={part})
    return [pick_from_row(row) for row in picks_table.to_pylist()]


def prune(lake: Lake | Path, config: FeatureConfig, *, force: bool = False) -> dict[str, PruneCounts]:
    """Remove the rows of ``features`` and ``crops`` whose pick is gone or was re-ingested from a
    changed source (and, with ``force``, those of the current settings); per table, what went."""
    lake = lake if isinstance(lake, Lake) else Lake(lake)
    counts = {"features": PruneCounts(), "crops": PruneCounts()}
    layouts = {"features": FEATURE_LAYOUT, "crops": crop_layout(config)}
    found = {*lake.partitions("picks"), *lake.partitions("features"), *lake.partitions("crops")}
    with lake.transaction(app_id=APP_ID) as tx:  # one commit: the rows go, their rewrites come
        for part in sorted(found):
            picks = {p.pick_id: p.source_id for p in _committed_picks(lake, part)}
            for table, files in _scan(lake, part, picks, config, force=force).items():
                change = remove_stale(files, layouts[table], lake=lake.path, table=table, part=part)
                tx.remove(table, change.removed)
                tx.add(table, change.added)
                counts[table].add(change.counts)
    return counts


def plan(
    lake: Lake | Path, config: FeatureConfig, *, force: bool = False
) -> tuple[FeatureRunReport, list[Task]]:
    """The tasks that bring the lake's ``features`` and ``crops`` up to date; stale rows (see
    :func:`prune`) do not count as done. Reads only."""
    lake = lake if isinstance(lake, Lake) else Lake(lake)
    report = FeatureRunReport()
    tasks: list[Task] = []
    reader = _SceneReader(lake)
    for part in lake.partitions("picks"):
        report.partitions += 1
        picks = _committed_picks(lake, part)
        report.picks += len(picks)
        ids = {p.pick_id for p in picks}
        rows = _scan(lake, part, {p.pick_id: p.source_id for p in picks}, config, force=force)
        done_features = {
            str(pid)
            for f in rows["features"]
            for pid, version in f.kept
            if version == registry.FEATURE_SET_VERSION
        }
        variants = wanted_variants(config)
        keys: dict[tuple[object, ...], str] = {crop_key(v, config): v for v in variants}
        done_crops = {
            (str(key[0]), keys[key[1:]]) for f in rows["crops"] for key in f.kept if key[1:] in keys
        }
        report.features_up_to_date += len(done_features)
        report.crops_up_to_date += len(done_crops)
        want_features = ids - done_features
        want_crops = {
            pid: todo_variants
            for pid in ids
            if (todo_variants := tuple(v for v in variants if (pid, v) not in done_crops))
        }
        todo = [p for p in picks if p.pick_id in want_features or p.pick_id in want_crops]
        if not todo:
            continue
        src = reader.sources(part, {p.scene_id for p in todo})
        # In image order, so that a batch reads whole row groups of scene_images.
        far = ImageLocation(Path("\uffff"), 0)  # scenes without images sort last
        todo.sort(
            key=lambda p: (
                str(src.images.get(p.scene_id, far).path),
                src.images.get(p.scene_id, far).row_group,
            )
        )
        for batch in _batches(todo, _batch_size(len(todo), config)):
            scene_ids = {p.scene_id for p in batch}
            batch_ids = {p.pick_id for p in batch}
            tasks.append(
                Task(
                    lake=lake.path,
                    partition=part,
                    picks=batch,
                    intrinsics={s: src.intrinsics[s] for s in scene_ids if s in src.intrinsics},
                    segments={s: src.segments[s] for s in scene_ids if s in src.segments},
                    images={s: src.images[s] for s in scene_ids if s in src.images},
                    want_features=frozenset(want_features & batch_ids),
                    want_crops={pid: want_crops[pid] for pid in batch_ids if pid in want_crops},
                    config=config,
                )
            )
    return report, tasks


def _batch_size(todo: int, config: FeatureConfig) -> int:
    """``batch_picks``, or less so that every worker gets a few tasks of a small partition (but no
    fewer than 32 picks a task: each writes its own files)."""
    if config.workers <= 1:
        return config.batch_picks
    return max(min(config.batch_picks, 32), min(config.batch_picks, -(-todo // (4 * config.workers))))


def _batches(picks: list[Pick], size: int) -> Iterator[list[Pick]]:
    """Batches of about ``size`` picks that never split a scene (its images are decoded once)."""
    by_scene: dict[str, list[Pick]] = {}
    for pick in picks:
        by_scene.setdefault(pick.scene_id, []).append(pick)
    batch: list[Pick] = []
    for scene_picks in by_scene.values():
        if batch and len(batch) + len(scene_picks) > size:
            yield batch
            batch = []
        batch += scene_picks
    if batch:
        yield batch


def _run_task(task: Task, *, progress: Progress) -> TaskResult:
    result = run_task(task)
    progress.advance(len(task.picks))
    return result


@contextlib.contextmanager
def _opencv_threads(n: int) -> Iterator[None]:
    """OpenCV on ``n`` threads in this process for the block."""
    before = cv2.getNumThreads()
    cv2.setNumThreads(n)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


def compute_features(
    lake: Lake | Path | str,
    config: FeatureConfig,
    *,
    progress: Progress = NULL_PROGRESS,
    on_task: Callable[[TaskResult], None] | None = None,
    force: bool = False,
    engine: Engine = Engine.LOCAL,
) -> FeatureRunReport:
    """Bring ``features`` and ``crops`` of ``lake`` up to date; see the module docstring. ``force``
    recomputes every row of the current settings. ``progress`` counts picks computed; tasks (batches
    of picks) run on ``config.workers`` workers of ``engine``, their results taken in plan order.
    Holds the lake's lock (`LakeLockedError` while another run writes the lake)."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    if not storage.is_dir(store.path / "picks"):
        msg = f"{store.path}: no picks table; run `pickeval ingest LOGS --lake {store.path}` first"
        raise LakeError(msg)
    with store.lock("pickeval features"):
        return _run_locked(store, config, progress=progress, on_task=on_task, force=force, engine=engine)


def _run_locked(
    lake: Lake,
    config: FeatureConfig,
    *,
    progress: Progress,
    on_task: Callable[[TaskResult], None] | None,
    force: bool,
    engine: Engine,
) -> FeatureRunReport:
    start = time.perf_counter()
    removed = prune(lake, config, force=force)
    report, tasks = plan(lake, config)
    report.removed = removed
    total = sum(len(t.picks) for t in tasks)
    if total:
        progress.start(total, "features")
    # OpenCV on one thread here too, as in the workers: one process per core.
    results = run_tasks(_run_task, tasks, workers=config.workers, engine=engine, progress=progress)
    with _opencv_threads(1), contextlib.closing(results):
        for result in results:
            lake.commit_files(result.files, app_id=APP_ID)  # the driver commits; workers only write
            report.result.add(result)
            if on_task is not None:
                on_task(result)
    if total:
        progress.finish()
    report.seconds = time.perf_counter() - start
    return report
