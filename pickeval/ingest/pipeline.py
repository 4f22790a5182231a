"""Ingest logs into the lake: one task per source, run in parallel, committed one by one.

A *source* is one log (a ROS 1 bag, a ROS 2 bag directory, an MCAP file) or the numbered pieces of a
ROS 1 bag split at a size limit (``name_0.bag``, ``name_1.bag``, ...), read as one stream so that a
scene and its pick on either side of a split stay together.

:func:`ingest_source` (the task; runs in a worker) hashes the source, reads it once through the reader
layer, associates scenes and picks and writes its part files into a staging folder. :func:`ingest`
(the orchestrator) runs the tasks on an engine and commits each finished source in input order, so the
outcome is the same for any number of workers: stale rows of a changed source are removed, rows whose
scene or pick another source already holds are quarantined as duplicates (the first source to be
committed keeps them), the files move into place and the manifest records the source.
"""

from __future__ import annotations

import contextlib
import re
import shutil
import tempfile
import time
import uuid
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from pickeval.engine import NULL_PROGRESS, Engine, Progress
from pickeval.engine import run as run_tasks
from pickeval.errors import ConfigError, LogReadError, PickevalError
from pickeval.ingest import quarantine as q
from pickeval.ingest.association import SceneAssembler
from pickeval.ingest.commit import LakeCommitter
from pickeval.ingest.fetch import fetch_source, remove_copy, search_remote
from pickeval.ingest.results import HELD_BACK_EARLIER, SKIPPED, IngestReport, SourceResult, SourceTask
from pickeval.ingest.topic_map import ATTEMPT, CANDIDATES, OUTCOME, SEGMENTS, TopicMap, default_topic_map
from pickeval.ingest.upload import upload_parts
from pickeval.lake import storage
from pickeval.lake.layout import LOCK_FILE, STAGING, PartitionValueError, encode_value
from pickeval.lake.manifest import FAILED, HELD, OK, PARTIAL, content_hash
from pickeval.lake.parquet import PartWriter
from pickeval.lake.snapshot import MANIFEST_TABLE
from pickeval.lake.store import Lake
from pickeval.lake.transaction import PENDING_FILE
from pickeval.logs.reader import LogSource, open_log, search_logs
from pickeval.schemas.images import AUTO, scene_codecs

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

__all__ = ["IngestOptions", "IngestReport", "SourceResult", "group_sources", "ingest", "ingest_source"]

_ROS1_SPLIT = re.compile(r"^(?P<prefix>.+)_(?P<index>\d+)\.bag$")
_CELL_ROLES = (CANDIDATES, SEGMENTS, ATTEMPT, OUTCOME)


@dataclass(frozen=True)
class IngestOptions:
    """How to ingest: the topic map, the engine and its workers, and whether to redo known sources."""

    topic_map: TopicMap = field(default_factory=default_topic_map)
    workers: int = 1
    engine: Engine | str = Engine.LOCAL  # a name ("ray") is parsed to an Engine
    force: bool = False
    codec: str = AUTO  # blob codec of scene images, or auto: one per modality

    def __post_init__(self) -> None:
        if self.workers < 1:
            msg = f"workers must be at least 1, got {self.workers}"
            raise ConfigError(msg)
        object.__setattr__(self, "engine", Engine.parse(self.engine))  # EngineError names the engines
        scene_codecs(self.codec)  # raises ValueError naming the unknown codec or column


def group_sources(logs: Sequence[Path]) -> list[tuple[Path, ...]]:
    """Group the numbered pieces of split ROS 1 bags; every other log is a source of its own."""
    groups: dict[tuple[Path, str], list[Path]] = {}
    order: list[tuple[Path, str]] = []
    for log in logs:
        match = _ROS1_SPLIT.match(log.name) if log.is_file() else None
        key = (log.parent, match["prefix"]) if match else (log, "")
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append(log)
    out = []
    for key in order:
        members = groups[key]
        if key[1]:
            members.sort(key=lambda p: int(_ROS1_SPLIT.match(p.name)["index"]))  # type: ignore[index]
        out.append(tuple(members))
    return out


def source_name(paths: tuple[Path, ...]) -> str:
    if len(paths) == 1:
        return storage.uri(paths[0])
    match = _ROS1_SPLIT.match(paths[0].name)
    assert match is not None
    return str(paths[0].parent / f"{match['prefix']}_*.bag")


# --- the per-source task ----------------------------------------------------------------------------
def ingest_source(task: SourceTask, *, progress: Progress = NULL_PROGRESS) -> SourceResult:
    """Read one source into part files under ``task.staging``; never raises for a bad log.

    ``progress`` counts the contract messages read of those the log's index announces."""
    started = time.perf_counter()
    scratch = None
    if task.lake is not None:  # on S3: this worker's own scratch, no path of the driver's machine
        scratch = Path(tempfile.mkdtemp(prefix="pickeval-worker-"))
        task = replace(task, staging=scratch / STAGING)
    fetched = task.staging / f"fetched-{uuid.uuid4().hex[:8]}"
    try:
        if any(storage.is_remote(p) for p in task.paths):  # fetched to local scratch, hashed meanwhile
            local, source_id, size = fetch_source(task.paths, fetched)
            task = replace(task, paths=local)
        else:
            source_id, size = content_hash(task.paths)
    except OSError as err:
        remove_copy(scratch or fetched)
        return SourceResult(
            task.index, task.name, FAILED, f"{task.name}: cannot be read ({err.strerror or err})"
        )
    try:
        result = _ingest_read(task, source_id, size, started, progress)
        staged_at = result.staging
        if task.lake is not None and staged_at is not None:  # on S3: to the lake, from here
            try:
                result = upload_parts(result, task.lake)
            except OSError as err:
                shutil.rmtree(staged_at, ignore_errors=True)
                reason = f"{task.name}: its part files cannot be uploaded to the lake ({err})"
                return SourceResult(task.index, task.name, FAILED, reason, source_id, size)
        return result
    finally:
        remove_copy(fetched)
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)


def _ingest_read(
    task: SourceTask, source_id: str, size: int, started: float, progress: Progress
) -> SourceResult:
    if source_id in task.held_ids:
        return SourceResult(task.index, task.name, SKIPPED, HELD_BACK_EARLIER, source_id, size)
    if source_id in task.known_ids:
        return SourceResult(task.index, task.name, SKIPPED, "already ingested", source_id, size)
    staging = task.staging / f"{source_id}-{uuid.uuid4().hex[:8]}"
    try:
        result = _read_source(task, source_id, size, staging, progress)
    except OSError as err:  # the staging folder cannot be written (disk full, permissions)
        shutil.rmtree(staging, ignore_errors=True)
        reason = f"{task.name}: its rows cannot be written to {task.staging} ({err.strerror or err})"
        return SourceResult(task.index, task.name, FAILED, reason, source_id, size)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return _with_time(result, time.perf_counter() - started)


def _with_time(result: SourceResult, seconds: float) -> SourceResult:
    return SourceResult(**{**result.__dict__, "seconds": seconds})


def _read_source(
    task: SourceTask, source_id: str, size: int, staging: Path, progress: Progress
) -> SourceResult:
    tmap = task.topic_map
    sources: list[LogSource] = []
    failures: list[str] = []
    try:
        for path in task.paths:
            try:
                sources.append(open_log(path))
            except LogReadError as err:
                failures.append(str(err))
        if not sources:
            return SourceResult(task.index, task.name, FAILED, "; ".join(failures), source_id, size)
        readers = ",".join(sorted({s.format for s in sources}))
        if not any(tmap.role_of(t) is not None for s in sources for t in s.topics):
            present = sorted({t for s in sources for t in s.topics})
            reason = (
                f"{task.name}: none of the topics of topic map {tmap.name!r} is in this log "
                f"(it has {', '.join(present) or 'no topics'}); pass --topic-map for this cell"
            )
            return SourceResult(task.index, task.name, FAILED, reason, source_id, size, readers)
        cell_id = _cell_id(sources, tmap, task.paths[0])
        try:
            encode_value(cell_id, column="cell_id")
        except PartitionValueError as err:
            return SourceResult(
                task.index, task.name, FAILED, f"{task.name}: {err}", source_id, size, readers
            )
        writer = PartWriter(staging, source_id=source_id)
        records = [q.QuarantineRecord(q.UNREADABLE_FILE, f) for f in failures]
        # One encoding thread per source: blobs compress beside the reading of the next messages.
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="pickeval-encode") as encoder:
            assembler = SceneAssembler(
                tmap, cell_id=cell_id, source_id=source_id, sink=writer.add, codec=task.codec, encoder=encoder
            )
            topic_counts = _stream(sources, tmap, assembler, records, progress)
            summary = assembler.finish()
        records = summary.quarantined + records
        fallback_date = q.utc_date(summary.first_stamp_ns) if summary.first_stamp_ns is not None else None
        for record in records:
            row = q.quarantine_row(
                record,
                source_id=source_id,
                source_path=task.name,
                cell_id=cell_id,
                fallback_date=fallback_date,
            )
            writer.add("quarantine", row)
        files = writer.close()
        losses = [r for r in records if r.kind not in q.DATA_KINDS]
        counts = {
            "rows": {**summary.rows, "quarantine": len(records)},
            "topics": dict(sorted(topic_counts.items())),
            "quarantine": dict(Counter(r.kind for r in records)),
        }
        return SourceResult(
            task.index, task.name, PARTIAL if losses else OK, "; ".join(r.reason for r in losses[:3]),
            source_id, size, readers, cell_id, staging, tuple(files), tuple(summary.scene_ids),
            tuple(summary.pick_ids), counts,
        )  # fmt: skip
    finally:
        for source in sources:
            source.close()


def _stream(
    sources: list[LogSource],
    tmap: TopicMap,
    assembler: SceneAssembler,
    records: list[q.QuarantineRecord],
    progress: Progress,
) -> Counter[str]:
    """Feed the contract topics of every log to ``assembler``; return messages per topic.

    Topics outside the contract are never read: their counts come from the logs' own indexes.
    """
    counts: Counter[str] = Counter()
    wanted = _wanted_topics(sources, tmap, records)
    total = sum(s.topics[t].expected_count or 0 for s in sources for t in wanted if t in s.topics)
    progress.start(total or None)
    for source in sources:
        try:
            for item in source.messages(wanted):
                binding = tmap.role_of(item.topic)
                assert binding is not None  # only contract topics were asked for
                assembler.add(binding.role, item)
                counts[item.topic] += 1
                progress.advance()
        except LogReadError as err:
            records.append(q.QuarantineRecord(q.UNREADABLE_FILE, str(err)))
        records.extend(_losses(source))
        for topic, info in source.topics.items():
            if topic not in wanted:
                counts[topic] += info.expected_count or 0
    return counts


def _wanted_topics(sources: list[LogSource], tmap: TopicMap, records: list[q.QuarantineRecord]) -> set[str]:
    """Contract topics to read; a topic of another type than the map expects is quarantined whole."""
    wanted = set()
    for source in sources:
        for topic, info in source.topics.items():
            binding = tmap.role_of(topic)
            if binding is None:
                continue
            if info.msgtype != binding.msgtype:
                reason = (
                    f"{topic} holds {info.expected_count or 'some'} {info.msgtype} messages; topic map "
                    f"{tmap.name!r} expects {binding.msgtype} for role {binding.role}; fix the map"
                )
                records.append(q.QuarantineRecord(q.WRONG_TYPE, reason, topic))
                continue
            wanted.add(topic)
    return wanted


def _losses(source: LogSource) -> Iterator[q.QuarantineRecord]:
    for loss in source.losses:
        lost = f" ({loss.messages_lost} messages lost)" if loss.messages_lost else ""
        where = f"{loss.file}: " if loss.file is not None else ""
        yield q.QuarantineRecord(loss.kind, f"{where}{loss.reason}{lost}", loss.topic, None, loss.offset)


def _cell_id(sources: list[LogSource], tmap: TopicMap, first_path: Path) -> str:
    """The map's override, else the first ``cell_id`` in the messages, else the log's folder name."""
    if tmap.cell_id is not None:
        return tmap.cell_id
    for role in _CELL_ROLES:
        binding = tmap.binding(role)
        if binding is None:
            continue
        for source in sources:
            if binding.topic not in source.topics:
                continue
            for item in source.messages([binding.topic]):
                message = item.message
                cell = (
                    message.get("cell_id") if isinstance(message, dict) else getattr(message, "cell_id", None)
                )
                if cell:
                    return str(cell)
                break
    return first_path.resolve().parent.name or q.UNKNOWN_CELL


# --- orchestration ----------------------------------------------------------------------------------
def ingest(
    paths: Sequence[Path | str],
    lake: Path | str,
    *,
    options: IngestOptions | None = None,
    progress: Progress = NULL_PROGRESS,
) -> IngestReport:
    """Ingest every log under ``paths`` into ``lake``; see the module docstring.

    ``progress`` counts sources committed; each source gets a child bar of its messages read."""
    options = options or IngestOptions()
    created = not storage.is_remote(Path(lake)) and not Path(lake).exists()
    store = Lake(lake, create=True)
    try:
        report = _ingest_locked(store, paths, options, progress)
    finally:
        if created:
            _remove_if_unused(store)
    return report


def _remove_if_unused(store: Lake) -> None:
    """Remove the lake folder this ingest created when nothing was committed to it: a mistyped log
    path must not leave a new empty lake behind. Only the files an ingest writes before its first
    commit are removed; anything else keeps the folder."""
    ours = {LOCK_FILE, MANIFEST_TABLE, PENDING_FILE, STAGING}
    try:
        if not {p.name for p in store.path.iterdir()} <= ours or store.committed_sources():
            return
        for name in ours:
            target = store.path / name
            if target.is_dir():
                shutil.rmtree(target)
            else:
                target.unlink(missing_ok=True)
        store.path.rmdir()
    except (OSError, PickevalError):  # the folder is left as it is; the report says what happened
        return


def _ingest_locked(
    store: Lake, paths: Sequence[Path | str], options: IngestOptions, progress: Progress
) -> IngestReport:
    lake = store.path
    report = IngestReport()
    with store.lock("pickeval ingest"):
        committer = LakeCommitter(lake, store.manifest, force=options.force)
        committer.remove_leftovers()
        # On S3 the sources are staged on this machine's disk and uploaded at their commit.
        scratch = Path(tempfile.mkdtemp(prefix="pickeval-ingest-")) if storage.is_remote(lake) else lake
        staging = scratch / STAGING
        # Skipped unread: sources already committed, and damaged copies already held back.
        held = {e.source_id for e in committer.manifest.entries if e.status == HELD}
        known = frozenset() if options.force else frozenset(committer.manifest.committed_ids())
        held_back = frozenset() if options.force else frozenset(held)
        wanted = [Path(p) for p in paths]
        search = search_logs([p for p in wanted if not storage.is_remote(p)])
        report.skipped_paths = search.skipped_lines()
        remote = [log for p in wanted if storage.is_remote(p) for log in search_remote(p)]
        groups = group_sources(search.logs) + [(log,) for log in remote]
        # On S3 each worker uploads its part files itself (`upload_parts`): no path of this
        # machine is shared with the workers, which may run on other nodes.
        upload_to = lake if storage.is_remote(lake) else None
        tasks = [
            SourceTask(
                i,
                group,
                source_name(group),
                staging,
                options.topic_map,
                options.codec,
                known,
                held_back,
                upload_to,
            )
            for i, group in enumerate(groups)
        ]
        progress.start(len(tasks), "sources")
        bars = [progress.child(task.name) for task in tasks]
        # Results come in input order, whatever order the workers finish in: which of two sources
        # holding the same scene keeps it does not depend on timing.
        results = run_tasks(
            ingest_source, tasks, workers=options.workers, engine=options.engine, progress=bars
        )
        with contextlib.closing(results):  # a failed commit stops the workers at once
            for result in results:
                committed = committer.commit(result)
                report.results.append(committed)
                bars[committed.index].finish(committed.status)
                progress.advance()
        progress.finish()
        shutil.rmtree(staging if scratch == lake else scratch, ignore_errors=True)
    return report
