"""Expert features of every logged candidate of a scene: the ``candidate_features`` table.

The executed pick is one of about twenty candidates the picker logged for a scene (``candidates``
table). A model that is to act as the picker must score all of them, so each candidate gets the same
expert features as an executed pick, by the same code (`pickeval.features.expert.scene_features` on
the candidates as `Pick`s; `pick_features` is it for one pick). The work a scene shares is done once
per scene: decoding its depth and instance images, its segments, the tote floor and rectangle
(`SceneContext`), each target segment's region, shape, heights and occlusion; the windows around the
pick points (surface, cup rings and footprints, neighbours) are read for all candidates of the scene
at once; a task holds whole scenes.

A candidate's gripper is the one of its scene's executed pick (the logged cup positions and radius);
a scene without a pick takes those of another pick of its cell, and a cell without any pick leaves
the cup features NaN (``no_active_cups``).

Rows are keyed by ``(scene_id, candidate_index, feature_set_version)`` and carry the ``source_id`` of
their scene's ``scenes`` row. Incremental as ``features`` is: only candidates without a current row
are computed; rows of a scene that is gone or whose source was re-ingested with other content are
removed first (and so recomputed), and a second row of one key (two runs that computed the same
scene) is removed by the next run (:mod:`pickeval.features.prune`). ``force`` recomputes the rows of
the current feature set. Crops of candidates are not built.
"""

from __future__ import annotations

import contextlib
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from pickeval.engine import NULL_PROGRESS, Engine, Progress
from pickeval.engine import run as run_tasks
from pickeval.errors import LakeError
from pickeval.features import registry
from pickeval.features.expert import scene_features
from pickeval.features.pipeline import PICK_COLUMNS, _opencv_threads, _SceneReader
from pickeval.features.prune import PruneCounts, remove_stale, scan_partition
from pickeval.features.scene import SceneContext, SceneObservation
from pickeval.features.tasks import (
    FEATURE_LAYOUT,
    _error_reason,
    _guarded_features,
    _with_params,
    batch_digest,
    pick_from_row,
)
from pickeval.lake import storage
from pickeval.lake.images import ImageLocation, iter_blobs
from pickeval.lake.store import Lake
from pickeval.lake.transaction import write_new_file
from pickeval.schemas.lake import CANDIDATES, PARTITION_COLUMNS, with_format_version
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from pickeval.features.config import FeatureConfig
    from pickeval.features.expert import FeatureRow
    from pickeval.features.prune import FileRows
    from pickeval.features.scene import Pick
    from pickeval.lake.layout import Partition
    from pickeval.schemas.camera import Intrinsics

__all__ = [
    "CANDIDATE_FEATURES_SCHEMA",
    "CANDIDATE_KEY_COLUMNS",
    "CandidateRunReport",
    "candidate_features_file_schema",
    "compute_candidate_features",
    "of_candidate_feature_set",
    "scene_sources",
]

TABLE = "candidate_features"
APP_ID = "pickeval features --candidates"
CANDIDATE_KEY_COLUMNS: tuple[str, ...] = ("scene_id", "candidate_index", "feature_set_version")
# The candidate's own columns that a pick row has too (what `pick_from_row` reads), and its index.
CANDIDATE_COLUMNS: tuple[str, ...] = tuple(
    name for name in CANDIDATES.names if name in PICK_COLUMNS or name == "candidate_index"
)
_GRIPPER_COLUMNS = ("scene_id", "cup_x", "cup_y", "cup_radius", "cell_id")
_FILE_PREFIX = "part-cf"


def candidate_file_name(digest: str) -> str:
    """A ``candidate_features`` data file of the current feature set (its version in the name)."""
    return f"{_FILE_PREFIX}{registry.FEATURE_SET_VERSION}-{digest}.parquet"


def of_candidate_feature_set(version: int) -> Callable[[Path], bool]:
    """A test of whether a ``candidate_features`` data file holds rows of feature set ``version``."""
    prefix = f"{_FILE_PREFIX}{version}-"
    return lambda path: path.name.startswith(prefix)


def candidate_features_file_schema() -> pa.Schema:
    """Schema of one ``candidate_features`` file: the ``features`` columns with ``candidate_index``
    beside ``scene_id`` in place of ``pick_id``, stamped like the features files."""
    features = registry.features_file_schema()
    key = [
        pa.field("scene_id", pa.string(), nullable=False),
        pa.field("candidate_index", pa.int32(), nullable=False),
    ]
    rest = [f for f in features if f.name not in ("pick_id", "scene_id")]
    return pa.schema([*key, *rest], metadata=features.metadata)


CANDIDATE_FEATURES_SCHEMA: pa.Schema = pa.schema(
    [
        *candidate_features_file_schema(),
        pa.field(PARTITION_COLUMNS[0], pa.string(), nullable=False),
        pa.field(PARTITION_COLUMNS[1], pa.string()),
    ],
    metadata=with_format_version(candidate_features_file_schema()).metadata,
)
"""Schema of the ``candidate_features`` table as readers see it, partition columns included."""


@dataclass(frozen=True)
class CandidateTask:
    """Whole scenes of one partition: their candidates (as picks) and where their inputs lie."""

    lake: Path
    partition: Partition
    candidates: dict[str, list[tuple[int, Pick]]]  # scene_id -> (candidate_index, candidate)
    intrinsics: dict[str, Intrinsics | None]
    segments: dict[str, tuple[dict[int, int], dict[int, float]]]
    images: dict[str, ImageLocation]
    config: FeatureConfig

    @property
    def size(self) -> int:
        return sum(len(c) for c in self.candidates.values())


@dataclass
class CandidateResult:
    rows: int = 0
    reasons: Counter[str] = field(default_factory=Counter)
    files: list[Path] = field(default_factory=list)

    def add(self, other: CandidateResult) -> None:
        self.rows += other.rows
        self.reasons.update(other.reasons)
        self.files += other.files


@dataclass
class CandidateRunReport(Tabular):
    """What a run of ``pickeval features --candidates`` found and did."""

    partitions: int = 0
    scenes: int = 0
    candidates: int = 0
    up_to_date: int = 0
    result: CandidateResult = field(default_factory=CandidateResult)
    seconds: float = 0.0
    removed: PruneCounts = field(default_factory=PruneCounts)

    def to_arrow(self) -> pa.Table:
        """One row: candidates computed, up to date, stale rows removed, files, seconds."""
        return pa.Table.from_pylist(
            [
                {
                    "partitions": self.partitions,
                    "scenes": self.scenes,
                    "candidates": self.candidates,
                    "candidate_features_computed": self.result.rows,
                    "candidate_features_up_to_date": self.up_to_date,
                    "files_written": len(self.result.files),
                    "stale_rows_removed": self.removed.rows,
                    "seconds": self.seconds,
                }
            ]
        )

    def lines(self) -> list[str]:
        rate = self.result.rows / self.seconds if self.seconds > 0 else 0.0
        out = [
            f"candidates: {self.candidates} of {self.scenes} scenes in {self.partitions} partitions",
            f"candidate features: {self.result.rows} computed, {self.up_to_date} up to date "
            f"(feature set v{registry.FEATURE_SET_VERSION}); crops of candidates are not built",
            f"files written: {len(self.result.files)}, {self.seconds:.1f} s ({rate:.0f} candidates/s)",
        ]
        if self.removed.rows:
            out.append(
                f"candidate_features: {self.removed.rows} stale rows removed (scenes gone, re-ingested or "
                f"forced; {self.removed.files_rewritten} files rewritten, "
                f"{self.removed.files_removed} deleted)"
            )
        if self.result.reasons:
            items = ", ".join(f"{k} {v}" for k, v in sorted(self.result.reasons.items()))
            out.append(f"candidate features with NaN or null values: {items}")
        return out


def scene_sources(lake: Lake) -> dict[str, str]:
    """Each scene -> the source of its scenes row (the source its candidates were ingested from)."""
    scenes = lake.table("scenes", columns=["scene_id", "source_id"])
    return dict(
        zip(scenes.column("scene_id").to_pylist(), scenes.column("source_id").to_pylist(), strict=True)
    )


def _grippers(lake: Lake) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """The logged gripper (cup positions, radius) of each scene's executed pick, and one per cell
    for the scenes without a pick."""
    by_scene: dict[str, dict[str, Any]] = {}
    by_cell: dict[str, dict[str, Any]] = {}
    for row in lake.table("picks", columns=_GRIPPER_COLUMNS).to_pylist():
        if row["cup_x"] and row["cup_y"] and row["cup_radius"] is not None:
            by_scene.setdefault(row["scene_id"], row)
            by_cell.setdefault(row["cell_id"], row)
    return by_scene, by_cell


def _force_drop(force: bool) -> Callable[[tuple[object, ...]], bool] | None:
    return (lambda key: key[2] == registry.FEATURE_SET_VERSION) if force else None


def _scan(lake: Lake, part: Partition, sources: dict[str, str], *, force: bool) -> list[FileRows]:
    # `scan_partition` checks each row's source against its key's first column: here the scene.
    files = lake.files(TABLE, partitions={part})
    return scan_partition(files, CANDIDATE_KEY_COLUMNS, sources, drop=_force_drop(force))


def prune_candidates(lake: Lake, *, force: bool = False) -> PruneCounts:
    """Remove the ``candidate_features`` rows whose scene is gone or was re-ingested from a changed
    source, second rows of one key, and (``force``) the rows of the current feature set."""
    sources = scene_sources(lake)
    counts = PruneCounts()
    with lake.transaction(app_id=APP_ID) as tx:  # one commit: the rows go, their rewrites come
        for part in lake.partitions(TABLE):
            files = _scan(lake, part, sources, force=force)
            change = remove_stale(files, FEATURE_LAYOUT, lake=lake.path, table=TABLE, part=part)
            tx.remove(TABLE, change.removed)
            tx.add(TABLE, change.added)
            counts.add(change.counts)
    return counts


def plan_candidates(lake: Lake, config: FeatureConfig) -> tuple[CandidateRunReport, list[CandidateTask]]:
    """The tasks that bring ``candidate_features`` up to date (every candidate without a current row
    of this feature set), each of at most ``config.batch_picks`` whole scenes. Reads only."""
    report = CandidateRunReport()
    tasks: list[CandidateTask] = []
    sources = scene_sources(lake)
    by_scene, by_cell = _grippers(lake)
    reader = _SceneReader(lake)
    for part in lake.partitions("candidates"):
        report.partitions += 1
        rows = lake.table("candidates", columns=CANDIDATE_COLUMNS, partitions={part}).to_pylist()
        done = {
            (str(key[0]), int(str(key[1])))
            for f in _scan(lake, part, sources, force=False)
            for key in f.kept
            if key[2] == registry.FEATURE_SET_VERSION
        }
        todo: dict[str, list[tuple[int, Pick]]] = {}
        scenes: set[str] = set()
        for row in rows:
            scene_id, index = row["scene_id"], int(row["candidate_index"])
            scenes.add(scene_id)
            if (scene_id, index) in done:
                report.up_to_date += 1
                continue
            gripper = by_scene.get(scene_id) or by_cell.get(part.cell_id) or {}
            pick = pick_from_row(
                {
                    **row,
                    "pick_id": f"{scene_id}#{index}",
                    "cup_x": gripper.get("cup_x"),
                    "cup_y": gripper.get("cup_y"),
                    "cup_radius": gripper.get("cup_radius"),
                    "source_id": sources.get(scene_id, ""),
                }
            )
            todo.setdefault(scene_id, []).append((index, pick))
        report.scenes += len(scenes)
        report.candidates += len(rows)
        if not todo:
            continue
        src = reader.sources(part, set(todo))
        far = ImageLocation(Path("\uffff"), 0)  # scenes without images sort last
        # In image order, so that a task reads whole row groups of scene_images.
        ordered = sorted(
            todo, key=lambda s: (str(src.images.get(s, far).path), src.images.get(s, far).row_group)
        )
        for start in range(0, len(ordered), config.batch_picks):
            batch = ordered[start : start + config.batch_picks]
            tasks.append(
                CandidateTask(
                    lake=lake.path,
                    partition=part,
                    candidates={s: todo[s] for s in batch},
                    intrinsics={s: src.intrinsics[s] for s in batch if s in src.intrinsics},
                    segments={s: src.segments[s] for s in batch if s in src.segments},
                    images={s: src.images[s] for s in batch if s in src.images},
                    config=config,
                )
            )
    return report, tasks


def _observations(task: CandidateTask) -> Iterator[tuple[str, SceneObservation | None]]:
    """Each scene of the task with its decoded observation (None without a scenes row, or where the
    image index pointed at a row group that no longer holds it)."""
    for scene_id in task.candidates:
        if scene_id not in task.intrinsics:
            yield scene_id, None
        elif scene_id not in task.images:  # images quarantined: what the segments say remains
            segments = task.segments.get(scene_id, ({}, {}))
            yield scene_id, SceneObservation.from_blobs(scene_id, {}, task.intrinsics[scene_id], segments)
    located = {s: loc for s, loc in task.images.items() if s in task.intrinsics}
    found = set()
    # Expert features never look at colour: depth and instances only.
    for scene_id, blobs in iter_blobs(located, columns=("depth", "instances")):
        found.add(scene_id)
        segments = task.segments.get(scene_id, ({}, {}))
        yield scene_id, SceneObservation.from_blobs(scene_id, blobs, task.intrinsics[scene_id], segments)
    for scene_id in located.keys() - found:
        yield scene_id, None


def candidate_rows(task: CandidateTask) -> list[tuple[int, FeatureRow]]:
    """The feature rows of every candidate of the task, one scene decoded at a time."""
    config = task.config
    out: list[tuple[int, FeatureRow]] = []
    for scene_id, obs in _observations(task):
        ctx: SceneContext | None = None
        failed: str | None = None
        try:
            ctx = SceneContext.from_observation(obs, config) if obs is not None else None
        except Exception as err:  # one bad scene gets NaN features and a reason, as in `features`
            failed = _error_reason(err)
        indices = [index for index, _ in task.candidates[scene_id]]
        picks = [pick for _, pick in task.candidates[scene_id]]
        out.extend(zip(indices, _scene_rows(picks, obs, ctx, config, failed), strict=True))
    return out


def _scene_rows(
    picks: list[Pick],
    obs: SceneObservation | None,
    ctx: SceneContext | None,
    config: FeatureConfig,
    failed: str | None,
) -> list[FeatureRow]:
    """The candidates' rows, computed for the scene at once; where that fails in an unforeseen way,
    pick by pick, so that one bad candidate gets its "error:<exception>" and the others their
    features (a pick's values do not depend on the others: the same either way)."""
    if failed is None:
        with contextlib.suppress(Exception):  # each pick's own failure is recorded below
            return scene_features(picks, obs, ctx, config)
    return [_guarded_features(pick, obs, ctx, config, failed) for pick in picks]


def candidate_table(rows: list[tuple[int, FeatureRow]]) -> pa.Table:
    """The rows as a table of the ``candidate_features`` file schema."""
    names = registry.FEATURE_NAMES
    matrix = np.array([[r.values[n] for n in names] for _, r in rows], dtype=np.float32)
    matrix = matrix.reshape(len(rows), len(names))
    columns: dict[str, pa.Array] = {
        "scene_id": pa.array([r.pick.scene_id for _, r in rows], pa.string()),
        "candidate_index": pa.array([i for i, _ in rows], pa.int32()),
        "source_id": pa.array([r.pick.source_id or None for _, r in rows], pa.string()),
        "feature_set_version": pa.array([registry.FEATURE_SET_VERSION] * len(rows), pa.int32()),
        "nan_reason": pa.array([r.nan_reason for _, r in rows], pa.string()),
        **{name: pa.array(matrix[:, j], pa.float32()) for j, name in enumerate(names)},
    }
    return pa.Table.from_pydict(columns, schema=candidate_features_file_schema())


def run_candidate_task(task: CandidateTask, *, progress: Progress = NULL_PROGRESS) -> CandidateResult:
    """Compute the task's candidate features and write them as one file, moved into place whole."""
    rows = candidate_rows(task)
    result = CandidateResult()
    if rows:
        table = _with_params(candidate_table(rows), b"pickeval.feature_params", task.config.feature_params())
        digest = batch_digest([r.pick.pick_id for _, r in rows])
        stem = candidate_file_name(digest).removesuffix(".parquet")
        path = write_new_file(task.lake, TABLE, task.partition, stem, table, FEATURE_LAYOUT)
        result.rows = len(rows)
        result.reasons.update(reason for _, r in rows for reason in (r.nan_reason or "").split(";") if reason)
        result.files.append(path)
    progress.advance(task.size)
    return result


def compute_candidate_features(
    lake: Lake | Path | str,
    config: FeatureConfig,
    *,
    progress: Progress = NULL_PROGRESS,
    force: bool = False,
    engine: Engine = Engine.LOCAL,
) -> CandidateRunReport:
    """Bring ``candidate_features`` of ``lake`` up to date (see the module docstring) on
    ``config.workers`` workers of ``engine``; holds the lake's lock."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    if not storage.is_dir(store.path / "candidates"):
        msg = f"{store.path}: no candidates table; run `pickeval ingest LOGS --lake {store.path}` first"
        raise LakeError(msg)
    with store.lock("pickeval features --candidates"):
        start = time.perf_counter()
        removed = prune_candidates(store, force=force)
        report, tasks = plan_candidates(store, config)
        report.removed = removed
        total = sum(t.size for t in tasks)
        if total:
            progress.start(total, "candidate features")
        results = run_tasks(
            run_candidate_task, tasks, workers=config.workers, engine=engine, progress=progress
        )
        with _opencv_threads(1), contextlib.closing(results):
            for result in results:
                store.commit_files(result.files, app_id=APP_ID)  # the driver commits; workers only write
                report.result.add(result)
        if total:
            progress.finish()
        report.seconds = time.perf_counter() - start
    return report
