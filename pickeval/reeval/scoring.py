"""Scoring one checkpoint on the frozen test picks. It returns scores and the checkpoint's training
picks (the caller evaluates them with `pickeval.evaluate.evaluate_predictions`, which writes them) or
the reason the checkpoint is broken, and never raises for a broken checkpoint, so the others go on.

The checkpoints a scheduler re-evaluates are dropped into a folder by people and pipelines: untrusted.
A native loader fed a malformed file may crash the process that runs it (a segmentation fault, an
abort, the kernel's out-of-memory kill), which no ``except`` catches. `score_checkpoints` therefore
loads and scores each checkpoint in a child process of its own (forkserver, so the child holds none
of this process's threads, locks or open lake), ``workers`` of them at a time; a child that dies
comes back as that checkpoint's failure naming the signal or exit code, and the pass goes on. A child
stopped by SIGTERM, SIGINT or SIGHUP (a scheduler stopping the job) is no fault of the checkpoint: it
comes back as a cause outside the checkpoint, retried next pass. With Ray, each Ray task does the same.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from pickeval import engine as executor
from pickeval.engine import NULL_PROGRESS
from pickeval.errors import EngineError, LakeError, ModelError, PickevalError
from pickeval.evaluate import ModelScores
from pickeval.lake import Lake
from pickeval.models.predict import load_model, score_problem
from pickeval.models.training_picks import TrainingPicks, training_picks_of
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Generator, Sequence
    from multiprocessing.connection import Connection

    from pickeval.engine import Progress
    from pickeval.models.contract import ModelInfo

__all__ = [
    "ScoreResult",
    "ScoreTask",
    "check_scores",
    "score_checkpoint",
    "score_checkpoint_isolated",
    "score_checkpoints",
]

_STOPPED = {signal.SIGTERM, signal.SIGINT, signal.SIGHUP}  # a child stopped from outside, not crashed


@dataclass(frozen=True)
class ScoreTask:
    lake: str
    path: str
    checkpoint_id: str
    split: str
    role: str = "test"
    pick_ids: tuple[str, ...] | None = None  # the role's picks, when the caller read the split once


@dataclass(frozen=True)
class ScoreResult:
    checkpoint_id: str
    info: ModelInfo | None
    pick_ids: list[str] = field(default_factory=list)
    scores: list[float] = field(default_factory=list)
    error: str = ""
    lake_side: bool = False  # the error lies in the lake (a damaged file, missing inputs), not the checkpoint
    training_picks: TrainingPicks = field(default_factory=TrainingPicks.unknown)

    def model_scores(self) -> ModelScores:
        """The scores as `evaluate_predictions` takes them (a result without error only)."""
        if self.info is None:
            msg = f"checkpoint {self.checkpoint_id}: no scores to evaluate ({self.error or 'no model info'})"
            raise ModelError(msg)
        return ModelScores(self.info, dict(zip(self.pick_ids, self.scores, strict=True)), self.training_picks)


def check_scores(info: ModelInfo, asked: Sequence[str], ids: Sequence[str], scores: object) -> str:
    """Why these scores cannot be stored ('' when they can): those of
    :func:`pickeval.models.predict.score_problem`, or nothing scored."""
    problem = score_problem(info, asked, ids, scores)
    if problem:
        return problem
    values = np.asarray(scores)
    if values.size == 0:
        return (
            f"{info.name} ({info.model_id[:12]}): scored none of the {len(asked)} test picks; are its "
            "inputs in the lake "
            "(`pickeval features`, the feature set version it was trained on)?"
        )
    return ""


def score_checkpoint(task: ScoreTask, *, progress: Progress = NULL_PROGRESS) -> ScoreResult:
    """Load the checkpoint of ``task`` and score the test picks; a failure comes back as the result."""
    progress.start(1, Path(task.path).name)
    info = None
    try:
        model = load_model(Path(task.path))
        info = model.info
        lake = Lake(task.lake)
        asked = (
            list(task.pick_ids)
            if task.pick_ids is not None
            else [str(p) for p in read_split(lake, task.split, role=task.role).column("pick_id").to_pylist()]
        )
        if not asked:  # the lake's split, not the checkpoint: tried again next pass
            msg = f"split {task.split!r}: its {task.role} role holds no picks; nothing to score"
            return ScoreResult(task.checkpoint_id, info, error=msg, lake_side=True)
        ids, scores = model.predict(lake, asked)
        problem = check_scores(info, asked, ids, scores)
        if problem:
            # Nothing scored at all: the test picks' inputs are missing from the lake.
            return ScoreResult(task.checkpoint_id, info, error=problem, lake_side=not len(ids))
        values = np.asarray(scores, np.float64)
        return ScoreResult(
            task.checkpoint_id, info, list(ids), values.tolist(), training_picks=training_picks_of(model)
        )
    except PickevalError as err:
        return ScoreResult(task.checkpoint_id, info, error=str(err), lake_side=isinstance(err, LakeError))
    except Exception as err:  # a broken checkpoint may fail anywhere in its kind's loader
        return ScoreResult(task.checkpoint_id, info, error=f"{task.path}: {type(err).__name__}: {err}")
    finally:
        progress.finish()


# --- one child process per checkpoint ---------------------------------------------------------------
def _context() -> Any:
    """forkserver where there is one (a fork of a server that imported pickeval once: quick, and free
    of this process's threads and locks), spawn elsewhere."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([__name__])
        return context
    return multiprocessing.get_context("spawn")


def _child(task: ScoreTask, conn: Connection) -> None:
    """The child's work: score ``task`` and send the result back."""
    # Ctrl-C reaches the whole process group: stopping the pass is the parent's call, not the child's.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.dup2(2, 1)  # a native library printing to stdout would corrupt the parent's --json
    if sys.platform == "linux":  # die with the forkserver, which dies with the pass
        with contextlib.suppress(OSError, AttributeError):
            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG
    conn.send(score_checkpoint(task))
    conn.close()


def _death(task: ScoreTask, exitcode: int | None) -> ScoreResult:
    """The result of a child that died before sending one."""
    if exitcode is not None and exitcode < 0:
        signum = -exitcode
        name = signal.Signals(signum).name if signum in signal.valid_signals() else f"signal {signum}"
        if signum in _STOPPED:
            why = f"{task.path}: its scoring was stopped by {name} from outside; retried next pass"
            return ScoreResult(task.checkpoint_id, None, error=why, lake_side=True)
        cause = f"died of {name}" + (" (out of memory?)" if signum == signal.SIGKILL else "")
    else:
        cause = f"ended with exit code {exitcode} before returning a result"
    why = (
        f"{task.path}: loading or scoring it {cause}; its files are malformed or too large for "
        "this machine: retrain it or remove it"
    )
    return ScoreResult(task.checkpoint_id, None, error=why)


class _Scoring:
    """One checkpoint scored in a child process."""

    def __init__(self, context: Any, task: ScoreTask) -> None:
        self.task = task
        self.conn, theirs = context.Pipe(duplex=False)
        self.process = context.Process(target=_child, args=(task, theirs), name="pickeval-score")
        self.process.start()
        theirs.close()
        self.waitables = (self.conn, self.process.sentinel)

    def result(self) -> ScoreResult:
        """The child's result (call once one of ``waitables`` is ready; returns when it is done)."""
        got: ScoreResult | None = None
        try:
            if self.conn.poll():
                got = self.conn.recv()
        except (EOFError, OSError):
            got = None  # died while sending
        self.process.join()
        self.conn.close()
        if got is None or not isinstance(got, ScoreResult):
            return _death(self.task, self.process.exitcode)
        return got

    def kill(self) -> None:
        self.process.kill()
        self.process.join(timeout=5)
        self.conn.close()


def score_checkpoint_isolated(task: ScoreTask, *, progress: Progress = NULL_PROGRESS) -> ScoreResult:
    """`score_checkpoint` in a child process; the child's death is the checkpoint's failure."""
    progress.start(1, Path(task.path).name)
    child = _Scoring(_context(), task)
    try:
        wait(child.waitables)
        return child.result()
    finally:
        child.kill()
        progress.finish()


def score_checkpoints(
    tasks: Sequence[ScoreTask], *, workers: int = 1, engine: executor.Engine | str = executor.Engine.LOCAL
) -> Generator[ScoreResult, None, None]:
    """The result of every task, in the order of ``tasks``, each scored in a child process of its own:
    ``workers`` at a time (at most one per core), or as Ray tasks. Closing the iterator early kills
    the children still running."""
    if executor.Engine.parse(engine) is executor.Engine.RAY:
        yield from executor.run(score_checkpoint_isolated, tasks, workers=workers, engine=engine)
        return
    if workers < 1:
        msg = f"workers must be at least 1, got {workers}"
        raise EngineError(msg)
    width = min(workers, os.cpu_count() or 1)
    context = _context()
    running: dict[int, _Scoring] = {}
    done: dict[int, ScoreResult] = {}
    started = 0
    try:
        for index in range(len(tasks)):
            while index not in done:
                while started < len(tasks) and len(running) < width:
                    running[started] = _Scoring(context, tasks[started])
                    started += 1
                ready = set(wait([w for child in running.values() for w in child.waitables]))
                for key, child in list(running.items()):
                    if ready.intersection(child.waitables):
                        done[key] = child.result()
                        del running[key]
            yield done.pop(index)
    finally:
        for child in running.values():
            child.kill()
