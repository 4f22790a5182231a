"""One re-evaluation pass: find the checkpoints, evaluate the new ones on the frozen test picks,
record every attempt, rebuild the leaderboard.

Made for a scheduler. Idempotent: a checkpoint already in the registry (evaluated, or failed with
the same files) is not touched again, and a pass with nothing new writes nothing but says so. Two
passes never overlap: a pass holds the re-evaluation lock of the lake for its whole length, and a
second one fails at once with `LakeLockedError` (exit code 3). A broken checkpoint is recorded as
failed with its error while the others go on.

Scoring runs through the executor (`pickeval.engine`): here, in a pool of processes, or as Ray tasks
(``engine="ray"``); the scores come back to this process, which writes predictions and evaluations.
"""

from __future__ import annotations

import contextlib
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pickeval import engine as executor
from pickeval.errors import EXIT_FAILED, EXIT_OK, ConfigError, LakeLockedError, PickevalError
from pickeval.lake import Lake
from pickeval.lake.lock import lake_lock
from pickeval.models.checkpoint import METADATA_FILE
from pickeval.reeval.discover import FoundCheckpoint, describe, find_checkpoints
from pickeval.reeval.registry import EVALUATED, FAILED, CheckpointRecord, read_registry, record
from pickeval.reeval.scoring import ScoredModel, ScoreResult, ScoreTask, score_checkpoint
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from collections.abc import Callable

    from pickeval.evaluate import EvaluationOptions, EvaluationRun

__all__ = ["REEVAL_LOCK", "CheckpointOutcome", "ReevalResult", "reevaluate", "watch", "write_leaderboard"]

REEVAL_LOCK = ".pickeval-reeval.lock"
LEADERBOARD = "leaderboard"


@dataclass(frozen=True)
class CheckpointOutcome:
    record: CheckpointRecord
    new: bool  # evaluated (or failed) by this pass
    auc: float | None = None
    baseline_auc: float | None = None

    def line(self) -> str:
        r = self.record
        name = f"{r.name or '?'} {r.checkpoint_id[:12]} ({r.path})"
        if not self.new:
            return f"up to date  {name}: {r.status} on {r.recorded_at:%Y-%m-%d %H:%M}"
        if r.status == FAILED:
            return f"failed      {name}: {r.error}"
        versus = f" vs baseline {self.baseline_auc:.3f}" if self.baseline_auc is not None else ""
        auc = f"AUC {self.auc:.3f}{versus}" if self.auc is not None else "evaluated"
        return f"evaluated   {name}: {auc}, run {r.run_id}"


@dataclass(frozen=True)
class ReevalResult(Tabular):
    lake: Path
    split: str
    outcomes: tuple[CheckpointOutcome, ...]
    leaderboard: tuple[Path, ...] = ()
    warnings: tuple[str, ...] = field(default=())

    def to_arrow(self) -> pa.Table:
        """One row per checkpoint found: its registry record, whether this pass evaluated it, its AUC."""
        return pa.Table.from_pylist(
            [
                {**asdict(o.record), "new": o.new, "auc": o.auc, "baseline_auc": o.baseline_auc}
                for o in self.outcomes
            ]
        )

    @property
    def new(self) -> list[CheckpointOutcome]:
        return [o for o in self.outcomes if o.new]

    @property
    def failed(self) -> list[CheckpointOutcome]:
        return [o for o in self.new if o.record.status == FAILED]

    @property
    def exit_code(self) -> int:
        """0: every new checkpoint evaluated (or nothing new); 1: some failed this pass."""
        return EXIT_FAILED if self.failed else EXIT_OK

    def lines(self) -> list[str]:
        lines = [o.line() for o in self.outcomes]
        if not self.new:
            lines.append(
                f"nothing new: {len(self.outcomes)} checkpoints already in the registry; nothing written"
            )
        else:
            done = len(self.new) - len(self.failed)
            known = len(self.outcomes) - len(self.new)
            lines.append(f"{done} evaluated, {len(self.failed)} failed, {known} up to date")
        lines += [f"leaderboard: {p}" for p in self.leaderboard]
        lines += [f"warning: {w}" for w in self.warnings]
        return lines

    def to_json(self) -> dict[str, Any]:
        return {
            "lake": str(self.lake),
            "split": self.split,
            "nothing_new": not self.new,
            "exit_code": self.exit_code,
            "checkpoints": [{**o.record.to_json(), "new": o.new, "auc": o.auc} for o in self.outcomes],
            "leaderboard": [str(p) for p in self.leaderboard],
            "warnings": list(self.warnings),
        }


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


def _failed(
    found: FoundCheckpoint, now: datetime, error: str, split: str, result: ScoreResult | None
) -> CheckpointRecord:
    info = result.info if result is not None else None
    kind, name = (info.kind, info.name) if info else describe(found.path)
    return CheckpointRecord(
        checkpoint_id=found.checkpoint_id,
        path=str(found.path),
        created=found.created,
        recorded_at=now,
        status=FAILED,
        model_id=info.model_id if info else "",
        kind=kind,
        name=name,
        error=error,
        split=split,
    )


def _evaluate(
    lake: Lake,
    result: ScoreResult,
    *,
    baseline: str,
    split: str,
    options: EvaluationOptions | None,
) -> EvaluationRun:
    from pickeval.evaluate import evaluate_models

    assert result.info is not None
    model = ScoredModel(result.info, result.pick_ids, result.scores)
    return evaluate_models(lake, [model], baseline=baseline, split=split, role="test", options=options)


def write_leaderboard(lake: Lake, out: Path) -> tuple[Path, ...]:
    from pickeval.reports.leaderboard import leaderboard_report
    from pickeval.reports.write import write_report

    report = leaderboard_report(lake)
    html, markdown = out / f"{LEADERBOARD}.html", out / f"{LEADERBOARD}.md"
    write_report(report, html)
    write_report(report, markdown, fmt="md")
    return html, markdown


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
    log: Any = None,
) -> ReevalResult:
    """One pass over the checkpoints under ``checkpoints``; the leaderboard goes to ``out`` (default:
    ``checkpoints``, or the folder above it when it is itself a checkpoint). ``log`` (a callable
    taking a line) hears one line per checkpoint as it is done."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    root = Path(checkpoints)
    if not root.is_dir():
        msg = f"--checkpoints {root}: no such folder"
        raise ConfigError(msg)
    say = log if log is not None else (lambda line: None)
    with lake_lock(store.path, "pickeval reeval", name=REEVAL_LOCK):
        frozen = _frozen_split(store, split)
        registry = read_registry(store)
        found = find_checkpoints(root)
        known = [f for f in found if f.checkpoint_id in registry]
        new = [f for f in found if f.checkpoint_id not in registry]
        outcomes: dict[str, CheckpointOutcome] = {}
        for f in known:
            outcomes[f.checkpoint_id] = CheckpointOutcome(registry[f.checkpoint_id], new=False)
        if not new:
            for f in known:
                say(outcomes[f.checkpoint_id].line())
            return ReevalResult(store.path, frozen, tuple(outcomes[f.checkpoint_id] for f in found))
        readable = [f for f in new if not f.error]
        for f in new:
            if f.error:
                rec = _failed(f, datetime.now(UTC), f.error, frozen, None)
                record(store, [rec])
                outcomes[f.checkpoint_id] = CheckpointOutcome(rec, new=True)
                say(outcomes[f.checkpoint_id].line())
        tasks = [ScoreTask(str(store.path), str(f.path), f.checkpoint_id, frozen) for f in readable]
        with contextlib.closing(
            executor.run(score_checkpoint, tasks, workers=workers, engine=engine)
        ) as results:
            for f, result in zip(readable, results, strict=True):
                outcomes[f.checkpoint_id] = _settle(
                    store, f, result, baseline=baseline, split=frozen, options=options
                )
                say(outcomes[f.checkpoint_id].line())
        for f in known:
            say(outcomes[f.checkpoint_id].line())
        # Never into a checkpoint folder: a file written there would change its content id.
        default_out = root.parent if (root / METADATA_FILE).exists() else root
        written = write_leaderboard(store, out if out is not None else default_out)
    return ReevalResult(store.path, frozen, tuple(outcomes[f.checkpoint_id] for f in found), written)


def _settle(
    lake: Lake,
    found: FoundCheckpoint,
    result: ScoreResult,
    *,
    baseline: str,
    split: str,
    options: EvaluationOptions | None,
) -> CheckpointOutcome:
    """Evaluate one scored checkpoint and record it, or record its failure."""
    if result.error or result.info is None:
        rec = _failed(found, datetime.now(UTC), result.error or "no model info", split, result)
        record(lake, [rec])
        return CheckpointOutcome(rec, new=True)
    try:
        run = _evaluate(lake, result, baseline=baseline, split=split, options=options)
    except PickevalError as err:
        rec = _failed(found, datetime.now(UTC), str(err), split, result)
        record(lake, [rec])
        return CheckpointOutcome(rec, new=True)
    info = result.info
    rec = CheckpointRecord(
        checkpoint_id=found.checkpoint_id,
        path=str(found.path),
        created=found.created,
        recorded_at=datetime.now(UTC),
        status=EVALUATED,
        model_id=info.model_id,
        kind=info.kind,
        name=info.name,
        run_id=run.run_id,
        split=split,
    )
    record(lake, [rec])
    auc = run.metric(info.model_id, "auc", method="scene_bootstrap").value
    base = run.metric(run.baseline.model_id, "auc", method="scene_bootstrap").value
    return CheckpointOutcome(rec, new=True, auc=auc, baseline_auc=base)


def watch(
    lake: Lake | Path | str,
    checkpoints: Path | str,
    *,
    interval_s: float,
    passes: int | None = None,
    on_pass: Callable[[ReevalResult], None] | None = None,
    on_locked: Callable[[LakeLockedError], None] | None = None,
    **options: Any,
) -> None:
    """Run `reevaluate` every ``interval_s`` seconds, ``passes`` times or until interrupted. A pass
    that finds another pass running is skipped (``on_locked`` hears it); ``on_pass`` hears every
    finished pass."""
    import time

    done = 0
    while passes is None or done < passes:
        started = time.monotonic()
        try:
            result = reevaluate(lake, checkpoints, **options)
        except LakeLockedError as err:
            if on_locked is not None:
                on_locked(err)
        else:
            if on_pass is not None:
                on_pass(result)
        done += 1
        if passes is not None and done >= passes:
            return
        time.sleep(max(0.0, interval_s - (time.monotonic() - started)))
