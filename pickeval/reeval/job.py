"""One re-evaluation pass: find the checkpoints, evaluate the new ones on the frozen test picks,
record every attempt, rebuild the leaderboard.

Made for a scheduler. Idempotent: a checkpoint already in the registry (evaluated, or failed with
the same files) is not touched again, and a pass with nothing new writes nothing but says so. Two
passes never overlap: a pass holds the re-evaluation lock of the lake for its whole length, and a
second one fails at once with `LakeLockedError` (exit code 3). A broken checkpoint is recorded as
failed with its error while the others go on.

A lake-side problem never condemns a checkpoint: a pass that finds the lake's writer lock held (an
ingest, `features --force`) is skipped with `LakeLockedError` before anything is scored, a split
whose test role cannot be evaluated refuses the pass, and a checkpoint that a damaged lake file or
missing inputs kept from its evaluation is *deferred*: listed with the cause, not recorded, tried
again next pass. Only what lies in the checkpoint's own files (damaged, tampered, another feature
set, bad scores) records it as failed, until its files change or ``retry_failed`` asks again.

Like is compared with like: every evaluation is recorded with the test set it was made on (a
fingerprint of the sorted test pick ids, and their number). When the split's test set changes (the
lake grew and the split was extended), the checkpoints evaluated on another are evaluated again on the
current one; so is a checkpoint whose stored evaluation is gone (set aside by `pickeval lake repair`).
A folder whose files change across a short wait (``settle_s``: still being copied) is not judged: it
is listed as waiting and looked at next pass. Files are hashed only when their size, mtime or inode
changed (`pickeval.reeval.digests`), so a pass with nothing new reads no checkpoint's bytes.

SIGTERM or SIGINT stop a pass between checkpoints (`pickeval.reeval.interrupts`): what was recorded
stays recorded, the rest is evaluated next pass, and :class:`PassInterrupted` says so in one line.

Each checkpoint is loaded and scored in a child process of its own (`pickeval.reeval.scoring`),
``workers`` at a time, or as Ray tasks (``engine="ray"``): one that crashes its loader fails alone. The
scores come back to this process, which writes predictions and evaluations.
"""

from __future__ import annotations

import contextlib
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pickeval import engine as executor
from pickeval.errors import ConfigError, LakeError, LakeLockedError, ModelError, PickevalError
from pickeval.lake import Lake
from pickeval.lake.lock import lake_lock
from pickeval.models.checkpoint import METADATA_FILE
from pickeval.reeval.digests import DIGEST_CACHE, DigestCache
from pickeval.reeval.discover import FoundCheckpoint, describe, find_checkpoints, unsettled
from pickeval.reeval.interrupts import PassInterrupted, deferred, stoppable
from pickeval.reeval.outcome import CheckpointOutcome, ReevalResult
from pickeval.reeval.registry import (
    DEFERRED,
    EVALUATED,
    FAILED,
    SKIPPED,
    WAITING,
    CheckpointRecord,
    pick_set_digest,
    read_registry,
    record,
)
from pickeval.reeval.scoring import ScoreResult, ScoreTask, score_checkpoints
from pickeval.reeval.standings import Standing, read_standings
from pickeval.schemas.results import EVALUATIONS

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from pickeval.evaluate import EvaluationOptions, EvaluationRun
    from pickeval.models.contract import ModelInfo

__all__ = ["LEADERBOARD", "REEVAL_LOCK", "reevaluate", "write_leaderboard"]

REEVAL_LOCK = ".pickeval-reeval.lock"
LEADERBOARD = "leaderboard"


def _frozen_split(lake: Lake, split: str | None) -> str:
    from pickeval.lake.results import read_result

    names = sorted(set(read_result(lake, "splits").column("split").to_pylist()))
    if split is not None:
        if split not in names:
            listed = ", ".join(names) or "none"
            msg = f"--split {split!r}: the lake {lake.path} has no such split (splits: {listed})"
            raise ConfigError(msg)
        return split
    if len(names) != 1:
        msg = (
            f"the lake {lake.path} has {len(names)} splits ({', '.join(names) or 'none'}); pass --split NAME "
            "for the frozen test picks (`pickeval split` makes one)"
        )
        raise ConfigError(msg)
    return str(names[0])


def _test_ids(lake: Lake, split: str) -> tuple[str, ...]:
    """The test picks of ``split`` (read once per pass: for the test set's fingerprint, the workers
    and the evaluation)."""
    from pickeval.splits import read_split

    return tuple(str(p) for p in read_split(lake, split, role="test").column("pick_id").to_pylist())


def _check_test_picks(lake: Lake, split: str, ids: Sequence[str]) -> None:
    """`ConfigError` when the pass could evaluate nothing on the test picks ``ids`` (none, or not both
    outcomes): a lake-side cause, so no checkpoint is recorded against it."""
    from pickeval.models.contract import labels_of

    labels = labels_of(lake, ids)[0]
    if labels.size < 4 or labels.all() or not labels.any():
        msg = (
            f"--split {split!r}: its test role holds {labels.size} picks ({int(labels.sum())} successes), "
            "too few to evaluate a checkpoint on; this pass is skipped and nothing recorded (extend the "
            "split with `pickeval split` or pass another --split)"
        )
        raise ConfigError(msg)


def _evaluate_again(
    lake: Lake, registry: dict[str, CheckpointRecord], test_set: str, test_picks: int
) -> dict[str, str]:
    """Why each evaluated checkpoint is evaluated again, by checkpoint id: its evaluation was made on
    another test set than the current one, or its stored rows are gone (set aside by `lake repair`)."""
    if not any(r.status == EVALUATED for r in registry.values()):
        return {}
    stored = set(lake.table("evaluations", columns=["run_id"], schema=EVALUATIONS).column(0).to_pylist())
    again = {}
    for cid, r in registry.items():
        if r.status != EVALUATED:
            continue
        if not r.test_set:
            again[cid] = "again: its test set was not recorded"
        elif r.test_set != test_set:
            again[cid] = f"again: the test set changed ({r.test_picks} -> {test_picks} picks)"
        elif r.run_id not in stored:
            again[cid] = f"again: its stored evaluation (run {r.run_id}) is gone from the lake"
    return again


def _writer_free(lake: Lake) -> None:
    """`LakeLockedError` when another run (an ingest, `features --force`) holds the lake's writer
    lock: the pass is skipped before a checkpoint is scored on a lake that is changing."""
    try:
        with lake_lock(lake.path, "pickeval reeval (checking the lake is free)"):
            pass
    except LakeLockedError as err:
        msg = f"{err}; this pass is skipped, nothing recorded (the next pass retries)"
        raise LakeLockedError(msg) from err


def _leaderboard_folder(root: Path, out: Path | None) -> Path:
    """Where the leaderboard goes: never into a checkpoint folder, whose content id a written file
    would change every pass."""
    if out is None:
        return root.parent if (root / METADATA_FILE).exists() else root
    for folder in (out.resolve(), *out.resolve().parents):
        if (folder / METADATA_FILE).exists():
            msg = (
                f"--out {out}: inside the checkpoint folder {folder}, whose content id the leaderboard "
                "would change on every pass; pass a folder outside it"
            )
            raise ConfigError(msg)
    return out


def _record_of(
    found: FoundCheckpoint,
    status: str,
    error: str,
    split: str,
    *,
    info: ModelInfo | None = None,
    run_id: str = "",
) -> CheckpointRecord:
    """The registry row of ``found``: named by its loaded model where there is one, else by its folder."""
    kind, name = (info.kind, info.name) if info is not None else describe(found.path)
    return CheckpointRecord(
        checkpoint_id=found.checkpoint_id,
        path=str(found.path),
        created=found.created,
        recorded_at=datetime.now(UTC),
        status=status,
        model_id=info.model_id if info is not None else "",
        kind=kind,
        name=name,
        error=error,
        run_id=run_id,
        split=split,
    )


def _failed(found: FoundCheckpoint, error: str, split: str, result: ScoreResult | None) -> CheckpointRecord:
    return _record_of(found, FAILED, error, split, info=result.info if result is not None else None)


def _deferred(
    found: FoundCheckpoint, error: str, split: str, result: ScoreResult | None
) -> CheckpointOutcome:
    """A checkpoint a lake-side problem kept from its evaluation: listed, never recorded."""
    rec = replace(_failed(found, "", split, result), status=DEFERRED)
    why = f"lake-side, not held against the checkpoint; retried next pass: {error}"
    return CheckpointOutcome(replace(rec, error=why), new=True)


def _waiting(found: FoundCheckpoint, split: str, settle_s: float) -> CheckpointOutcome:
    """A folder still being written: listed, never recorded, judged next pass."""
    why = f"its files changed within {settle_s:g} s (still being written or copied); judged next pass"
    return CheckpointOutcome(replace(_record_of(found, WAITING, "", split), error=why), new=True)


def _evaluate(
    lake: Lake,
    result: ScoreResult,
    *,
    baseline: str,
    split: str,
    members: Sequence[str],
    options: EvaluationOptions | None,
) -> EvaluationRun:
    from pickeval.evaluate import TrainTestOverlapError, evaluate_predictions, stored_scores

    try:
        return evaluate_predictions(
            lake,
            [result.model_scores()],
            baseline=stored_scores(lake, baseline, members),
            split=split,
            role="test",
            members=members,
            options=options,
        )
    except TrainTestOverlapError as err:
        # The one overlap rule: a model that learned from frozen test picks is not comparable on them.
        seen = "; ".join(o.sentence() for o in err.overlaps)
        msg = f"not comparable: {seen}; retrain it on a split whose test picks it was not trained on"
        raise ModelError(msg) from err


def write_leaderboard(lake: Lake, out: Path, *, test_set: str | None = None) -> tuple[Path, ...]:
    """``leaderboard.html`` and ``.md`` in ``out``, comparing the checkpoints evaluated on ``test_set``
    (default: the test set of the newest evaluation)."""
    from pickeval.reports.leaderboard import leaderboard_report
    from pickeval.reports.write import write_report

    report = leaderboard_report(lake, test_set=test_set)
    html, markdown = out / f"{LEADERBOARD}.html", out / f"{LEADERBOARD}.md"
    write_report(report, html)
    write_report(report, markdown, fmt="md")
    return html, markdown


def _refresh_leaderboard(
    lake: Lake, folder: Path, standings: list[Standing], *, changed: bool, test_set: str
) -> tuple[tuple[Path, ...], bool]:
    """The leaderboard files and whether this pass rebuilt them: after a pass that recorded
    something, or when they are missing or older than the newest record (a pass stopped before it
    wrote them); none while the registry is empty."""
    html, markdown = folder / f"{LEADERBOARD}.html", folder / f"{LEADERBOARD}.md"
    if not standings:
        return (), False
    newest = max(s.recorded_at for s in standings).timestamp()
    current = (
        html.exists() and markdown.exists() and min(html.stat().st_mtime, markdown.stat().st_mtime) >= newest
    )
    if current and not changed:
        return (html, markdown), False
    return write_leaderboard(lake, folder, test_set=test_set), True


def reevaluate(
    lake: Lake | Path | str,
    checkpoints: Path | str,
    *,
    split: str | None = None,
    baseline: str = "picker",
    out: Path | None = None,
    engine: executor.Engine | str = executor.Engine.LOCAL,
    workers: int = 1,
    options: EvaluationOptions | None = None,
    retry_failed: bool = False,
    settle_s: float = 1.0,
    log: Callable[[str], Any] | None = None,
) -> ReevalResult:
    """One pass over the checkpoints under ``checkpoints``; the leaderboard goes to ``out`` (default:
    ``checkpoints``, or the folder above it when it is itself a checkpoint). ``retry_failed``
    evaluates again the checkpoints recorded as failed. A checkpoint folder whose files change within
    ``settle_s`` seconds is still being written: it waits for the next pass. ``log`` (a callable taking
    a line) hears one line per checkpoint this pass evaluates, fails, defers or leaves waiting, as it
    is done."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    root = Path(checkpoints)
    if not root.is_dir():
        msg = f"--checkpoints {root}: no such folder"
        raise ConfigError(msg)
    if not 0 <= settle_s <= 3600:
        msg = f"--settle {settle_s!r}: give a wait of 0 to 3600 seconds (such as 2s)"
        raise ConfigError(msg)
    board = _leaderboard_folder(root, out)
    say = log if log is not None else (lambda line: None)
    with stoppable(), lake_lock(store.path, "pickeval reeval", name=REEVAL_LOCK):
        frozen = _frozen_split(store, split)
        registry = read_registry(store)
        cache = DigestCache.load(store.path / DIGEST_CACHE)
        groups: dict[str, list[FoundCheckpoint]] = {}
        for f in find_checkpoints(root, cache=cache):
            groups.setdefault(f.checkpoint_id, []).append(f)
        cache.save()
        members = _test_ids(store, frozen)
        current = pick_set_digest(members)
        again = _evaluate_again(store, registry, current, len(members))
        todo = [
            found[0]
            for cid, found in groups.items()
            if not found[0].skipped
            and (cid not in registry or cid in again or (retry_failed and registry[cid].status == FAILED))
        ]
        settled: dict[str, CheckpointOutcome] = {}
        busy = unsettled([f.path for f in todo], wait_s=settle_s)
        for f in todo:
            if f.path in busy:
                settled[f.checkpoint_id] = _waiting(f, frozen, settle_s)
                say(settled[f.checkpoint_id].line())
        todo = [f for f in todo if f.path not in busy]
        if todo:
            _writer_free(store)
            _check_test_picks(store, frozen, members)
            try:
                _settle_all(
                    store,
                    todo,
                    settled,
                    say,
                    baseline=baseline,
                    split=frozen,
                    members=members,
                    options=options,
                    engine=engine,
                    workers=workers,
                    again=again,
                )
            except PassInterrupted as err:
                msg = (
                    f"{err.signal_name}: the pass stopped after {len(settled)} of {len(todo)} new "
                    "checkpoints; what was recorded stays recorded, the rest are evaluated next pass"
                )
                raise PassInterrupted(err.signum, msg) from None
        standings = read_standings(store, test_set=current)
        by_id = {s.checkpoint_id: s for s in standings}
        outcomes = []
        for cid, found in groups.items():
            paths = tuple(str(f.path) for f in found)
            if found[0].skipped:
                rec = _record_of(found[0], SKIPPED, found[0].skipped, frozen)
                outcomes.append(CheckpointOutcome(rec, new=False, paths=paths))
            elif cid in settled:
                outcomes.append(replace(settled[cid], paths=paths))
            else:
                stand = by_id.get(cid)
                auc, base = (stand.auc, stand.baseline_auc) if stand is not None else (None, None)
                outcomes.append(
                    CheckpointOutcome(registry[cid], new=False, auc=auc, baseline_auc=base, paths=paths)
                )
        recorded = any(o.status not in (DEFERRED, WAITING) for o in settled.values())
        written, rebuilt = _refresh_leaderboard(store, board, standings, changed=recorded, test_set=current)
    return ReevalResult(
        store.path, frozen, tuple(outcomes), written, standings=tuple(standings), rebuilt=rebuilt
    )


def _settle_all(
    store: Lake,
    todo: list[FoundCheckpoint],
    settled: dict[str, CheckpointOutcome],
    say: Callable[[str], Any],
    *,
    baseline: str,
    split: str,
    members: tuple[str, ...],
    options: EvaluationOptions | None,
    engine: executor.Engine | str,
    workers: int,
    again: dict[str, str],
) -> None:
    """Score and settle every checkpoint of ``todo`` into ``settled`` (filled as each is done, so a
    stopped pass knows how far it got); ``again`` says why an evaluated one is evaluated again."""
    for f in todo:
        if f.error:
            with deferred():
                rec = _failed(f, f.error, split, None)
                record(store, [rec])
                settled[f.checkpoint_id] = CheckpointOutcome(rec, new=True)
            say(settled[f.checkpoint_id].line())
    readable = [f for f in todo if not f.error]
    tasks = [
        ScoreTask(str(store.path), str(f.path), f.checkpoint_id, split, pick_ids=members) for f in readable
    ]
    # Each checkpoint is loaded in a child process: one that crashes its loader fails alone.
    with contextlib.closing(score_checkpoints(tasks, workers=workers, engine=engine)) as results:
        for f, result in zip(readable, results, strict=True):
            with deferred():
                settled[f.checkpoint_id] = _settle(
                    store,
                    f,
                    result,
                    baseline=baseline,
                    split=split,
                    members=members,
                    options=options,
                    done=len(settled),
                    total=len(todo),
                )
                if f.checkpoint_id in again and settled[f.checkpoint_id].status == EVALUATED:
                    settled[f.checkpoint_id] = replace(settled[f.checkpoint_id], note=again[f.checkpoint_id])
            say(settled[f.checkpoint_id].line())


def _settle(
    lake: Lake,
    found: FoundCheckpoint,
    result: ScoreResult,
    *,
    baseline: str,
    split: str,
    members: Sequence[str],
    options: EvaluationOptions | None,
    done: int,
    total: int,
) -> CheckpointOutcome:
    """Evaluate one scored checkpoint and record it, record its failure, or defer it (lake-side)."""
    if result.error or result.info is None:
        if result.lake_side:
            return _deferred(found, result.error, split, result)
        rec = _failed(found, result.error or "no model info", split, result)
        record(lake, [rec])
        return CheckpointOutcome(rec, new=True)
    try:
        run = _evaluate(lake, result, baseline=baseline, split=split, members=members, options=options)
    except LakeLockedError as err:
        msg = (
            f"{err}; the pass stopped after {done} of {total} new checkpoints, nothing recorded for "
            f"{found.path} (the next pass retries it)"
        )
        raise LakeLockedError(msg) from err
    except LakeError as err:
        return _deferred(found, str(err), split, result)
    except PickevalError as err:
        rec = _failed(found, str(err), split, result)
        record(lake, [rec])
        return CheckpointOutcome(rec, new=True)
    info = result.info
    rec = replace(
        _record_of(found, EVALUATED, "", split, info=info, run_id=run.run_id),
        test_set=pick_set_digest(members),
        test_picks=len(members),
    )
    record(lake, [rec])
    auc = run.metric(info.model_id, "auc", method="scene_bootstrap").value
    base = run.metric(run.baseline.model_id, "auc", method="scene_bootstrap").value
    return CheckpointOutcome(rec, new=True, auc=auc, baseline_auc=base)
