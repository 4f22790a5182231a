"""Re-evaluation loads every checkpoint in a child process of its own: a checkpoint whose loader
kills the process (a segmentation fault in a native library, the out-of-memory killer) is recorded as
failed with the signal that ended it, and the other checkpoints of the pass are still evaluated, with
one worker or several (``--workers 2`` used to end in a ``BrokenProcessPool`` traceback)."""

from __future__ import annotations

import multiprocessing
import os
import signal
from dataclasses import replace
from typing import TYPE_CHECKING

import pytest

from pickeval.engine import NULL_PROGRESS
from pickeval.errors import EXIT_FAILED, EXIT_OK
from pickeval.evaluate import EvaluationOptions
from pickeval.lake import Lake
from pickeval.reeval import DEFERRED, EVALUATED, FAILED, read_registry, reevaluate, scoring
from tests.adversarial._ckpt import edit_model_json, placed

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.engine import Progress
    from pickeval.reeval.outcome import ReevalResult

QUICK = EvaluationOptions(n_replicates=50)


def _tree(shallow_checkpoint: Path, root: Path, bad: str) -> Path:
    """Two good checkpoints (two ids: a note changes the second's) around ``bad``, a copy of the good."""
    placed(shallow_checkpoint, root / "a-good")
    placed(shallow_checkpoint, root / bad)
    (root / bad / "notes.txt").write_text("another id")
    (placed(shallow_checkpoint, root / "z-good") / "notes.txt").write_text("a third id")
    return root


def _by_name(result: ReevalResult) -> dict[str, str]:
    return {o.where[0].rsplit("/", 1)[-1]: o.status for o in result.outcomes}


@pytest.mark.parametrize("workers", [1, 2])
def test_a_malformed_model_json_fails_alone_in_a_real_child(
    workers: int, lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    placed(shallow_checkpoint, tree / "a-good")
    bad = placed(shallow_checkpoint, tree / "m-cyclic")

    def cyclic(trees: list[dict[str, object]]) -> None:
        tree0 = next(t for t in trees if len(t["left_children"]) >= 3)  # type: ignore[arg-type]
        tree0["left_children"][1] = 0  # type: ignore[index]

    edit_model_json(bad, cyclic)
    result = reevaluate(lake_copy, tree, options=QUICK, workers=workers)
    by_name = {o.where[0].rsplit("/", 1)[-1]: o for o in result.outcomes}
    assert by_name["a-good"].status == EVALUATED
    assert by_name["m-cyclic"].status == FAILED
    assert "not a model XGBoost can safely load" in by_name["m-cyclic"].record.error
    assert result.exit_code == EXIT_FAILED


def _dies(monkeypatch: pytest.MonkeyPatch, how: str, lake: Path, tree: Path) -> None:
    """Children forked from the test (so they see its patches): the child of the checkpoint
    ``m-crash`` ends ``how``, the others send the scores this process computed for them. A forked
    child must not run XGBoost itself: its OpenMP threads, used here before the fork, are not in
    the child, whose first parallel loop waits for them for ever (why scoring uses a forkserver)."""
    cached = {
        str(folder): scoring.score_checkpoint(scoring.ScoreTask(str(lake), str(folder), "", "default"))
        for folder in tree.iterdir()
        if folder.name != "m-crash"
    }

    def scored(task: scoring.ScoreTask, *, progress: Progress = NULL_PROGRESS) -> scoring.ScoreResult:
        del progress
        if task.path.endswith("m-crash"):
            if how == "exit":
                os._exit(3)
            os.kill(os.getpid(), getattr(signal, how))
        return replace(cached[task.path], checkpoint_id=task.checkpoint_id)

    monkeypatch.setattr(scoring, "_context", lambda: multiprocessing.get_context("fork"))
    monkeypatch.setattr(scoring, "score_checkpoint", scored)


@pytest.mark.parametrize(
    ("how", "workers", "said"),
    [
        ("SIGSEGV", 1, "died of SIGSEGV"),
        ("SIGSEGV", 2, "died of SIGSEGV"),
        ("SIGKILL", 2, "died of SIGKILL (out of memory?)"),
        ("exit", 1, "ended with exit code 3"),
    ],
)
def test_a_child_that_dies_is_its_checkpoints_failure_and_the_pass_goes_on(
    how: str,
    workers: int,
    said: str,
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    tree = _tree(shallow_checkpoint, tmp_path / "checkpoints", "m-crash")
    _dies(monkeypatch, how, lake_copy, tree)
    result = reevaluate(lake_copy, tree, options=QUICK, workers=workers)
    assert _by_name(result) == {"a-good": EVALUATED, "m-crash": FAILED, "z-good": EVALUATED}
    (crashed,) = (o for o in result.outcomes if o.status == FAILED)
    assert said in crashed.record.error and "m-crash" in crashed.record.error
    assert result.exit_code == EXIT_FAILED
    again = reevaluate(lake_copy, tree, options=QUICK, workers=workers)
    assert not again.new and again.exit_code == EXIT_OK


def test_a_child_stopped_by_sigterm_is_retried_not_failed(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = _tree(shallow_checkpoint, tmp_path / "checkpoints", "m-crash")
    _dies(monkeypatch, "SIGTERM", lake_copy, tree)
    result = reevaluate(lake_copy, tree, options=QUICK, workers=2)
    assert _by_name(result) == {"a-good": EVALUATED, "m-crash": DEFERRED, "z-good": EVALUATED}
    assert [r.status for r in read_registry(Lake(lake_copy)).values()] == [EVALUATED, EVALUATED]
    monkeypatch.undo()  # the real children (forkserver) and scoring
    later = reevaluate(lake_copy, tree, options=QUICK)
    assert _by_name(later)["m-crash"] == EVALUATED
