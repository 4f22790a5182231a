"""Re-evaluation as an operator finds it: a pretraining folder skipped (not failed), a copied checkpoint
one model with two paths, the standings on every pass, `--watch` lines stamped and quiet, SIGTERM
stopping a pass cleanly, and lake-side causes that never condemn a checkpoint."""

from __future__ import annotations

import json
import multiprocessing
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_LOCKED, EXIT_OK, EXIT_USAGE, ConfigError
from pickeval.evaluate import EvaluationOptions
from pickeval.lake import Lake
from pickeval.lake.lock import lake_lock
from pickeval.lake.results import read_result
from pickeval.models.checkpoint import read_checkpoint, write_checkpoint
from pickeval.reeval import (
    DEFERRED,
    EVALUATED,
    FAILED,
    NOT_SCORABLE,
    SKIPPED,
    PassInterrupted,
    WatchLog,
    find_checkpoints,
    folder_digest,
    read_registry,
    reevaluate,
)
from pickeval.reeval import job as reeval_job
from pickeval.reeval.interrupts import stoppable
from pickeval.reeval.registry import CheckpointRecord, record
from pickeval.splits import SplitRule, make_split

if TYPE_CHECKING:
    from multiprocessing.synchronize import Event

    from pickeval.reeval import ReevalResult

runner = CliRunner()
QUICK = EvaluationOptions(n_replicates=50)


def _place(checkpoint: Path, at: Path) -> Path:
    shutil.copytree(checkpoint, at)
    return at


def _as_pretraining(folder: Path) -> Path:
    """A folder as `train deep` leaves its ``<out>.pretrain``: a checkpoint of the pretraining kind."""
    meta = read_checkpoint(folder)
    (folder / "pickeval-model.json").unlink()
    write_checkpoint(folder, replace(meta, kind="deep-pretrain"), list(meta.files))
    return folder


def test_the_pretraining_kind_is_the_one_train_deep_stamps() -> None:
    finetune = pytest.importorskip("pickeval.models.deep.finetune", reason="torch is not installed")
    assert finetune.PRETRAIN_KIND in NOT_SCORABLE


def test_a_pretraining_folder_is_skipped_with_its_reason_never_failed(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "models"
    _place(shallow_checkpoint, tree / "deep")  # stands for the finetuned model beside it
    _as_pretraining(_place(shallow_checkpoint, tree / "deep.pretrain"))
    result = reevaluate(lake_copy, tree, options=QUICK)
    assert result.exit_code == EXIT_OK
    by_path = {o.where[0].rsplit("/", 1)[-1]: o for o in result.outcomes}
    assert by_path["deep"].status == EVALUATED
    assert by_path["deep.pretrain"].status == SKIPPED and not by_path["deep.pretrain"].new
    line = by_path["deep.pretrain"].line()
    assert line.startswith("skipped") and "pretraining checkpoint" in line and "upgrade" not in line
    assert "1 skipped (not scorable)" in result.summary()
    registry = read_registry(Lake(lake_copy))
    assert [r.status for r in registry.values()] == [EVALUATED]  # the skipped folder is not recorded
    again = reevaluate(lake_copy, tree, options=QUICK)
    assert not again.new and again.exit_code == EXIT_OK and len(again.skipped) == 1


def test_a_copied_checkpoint_is_one_model_listed_once_under_each_of_its_paths(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    original = _place(shallow_checkpoint, tree / "a-original")
    copy = _place(shallow_checkpoint, tree / "b-copy")
    first = reevaluate(lake_copy, tree, options=QUICK)
    (outcome,) = first.outcomes  # evaluated once, not once per folder
    assert outcome.new and outcome.where == (str(original), str(copy))
    assert len(read_registry(Lake(lake_copy))) == 1
    assert len(set(read_result(Lake(lake_copy), "evaluations").column("run_id").to_pylist())) == 1
    third = _place(shallow_checkpoint, tmp_path / "checkpoints" / "c-third")
    later = reevaluate(lake_copy, tree, options=QUICK)
    (known,) = later.outcomes
    line = known.line()
    assert line.startswith("up to date") and "AUC" in line
    for path in (original, copy, third):
        assert line.count(str(path) + ",") + line.count(str(path) + ")") == 1
    assert known.where == (str(original), str(copy), str(third))


def test_a_linked_checkpoint_folder_is_a_second_path_and_a_link_cycle_ends(
    shallow_checkpoint: Path, tmp_path: Path
) -> None:
    runs = tmp_path / "runs"
    v3 = _place(shallow_checkpoint, runs / "v3")
    (runs / "current").symlink_to(v3, target_is_directory=True)
    (runs / "deeper").mkdir()
    (runs / "deeper" / "up").symlink_to(runs, target_is_directory=True)  # a cycle
    found = find_checkpoints(runs)
    assert [f.path for f in found] == [runs / "current", v3]
    assert found[0].checkpoint_id == found[1].checkpoint_id == folder_digest(v3)


def test_json_gives_the_standings_and_the_leaderboard_on_every_pass(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    args = ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree), "--json", "--replicates", "50"]
    first = runner.invoke(app, args)
    assert first.exit_code == EXIT_OK, first.output
    second = runner.invoke(app, args)
    assert second.exit_code == EXIT_OK, second.output
    before, after = json.loads(first.stdout), json.loads(second.stdout)
    assert after["nothing_new"] is True and after["leaderboard_rebuilt"] is False
    assert after["leaderboard"] == before["leaderboard"] and len(after["leaderboard"]) == 2
    (entry,) = after["checkpoints"]
    assert entry["new"] is False and entry["auc"] == before["checkpoints"][0]["auc"] is not None
    (standing,) = after["standings"]
    assert standing == before["standings"][0]
    low, high = standing["auc_interval"]
    assert low < standing["auc"] < high and standing["status"] == EVALUATED
    assert standing["baseline_auc"] is not None and standing["test_picks"] > 0
    # best as the leaderboard stars it: significantly better than the baseline (one checkpoint: Holm = p)
    decided = standing["delong_p"] <= 0.05 and standing["auc_difference"] > 0
    assert standing["best"] is decided
    (markdown,) = [path for path in after["leaderboard"] if path.endswith(".md")]
    leaderboard = Path(markdown).read_text()
    assert (
        ("★" in leaderboard or "best" in leaderboard.lower()) if decided else "No checkpoint" in leaderboard
    )


def test_watch_stamps_every_line_and_repeats_nothing_that_did_not_change(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    lines: list[str] = []
    log = WatchLog(lines.append, clock=lambda: datetime(2026, 12, 22, 1, 2, 3, tzinfo=UTC))

    def one_pass() -> list[str]:
        start = len(lines)
        log.finished(reevaluate(lake_copy, tree, options=QUICK, log=log.checkpoint))
        return [line.removeprefix("2026-12-22T01:02:03Z ") for line in lines[start:]]

    first = one_pass()
    assert all(line.startswith("2026-12-22T01:02:03Z ") for line in lines)
    assert first[0].startswith("evaluated") and first[-1].startswith("pass 1: 1 evaluated")
    assert any(line.startswith("leaderboard: ") for line in first)
    assert one_pass() == ["pass 2: nothing new: 1 checkpoints already in the registry; nothing written"]
    _place(shallow_checkpoint, tree / "copy")  # a new path of a known checkpoint is a change
    third = one_pass()
    assert len(third) == 2 and third[0].startswith("up to date") and "copy" in third[0]
    shutil.rmtree(tree / "good")
    shutil.rmtree(tree / "copy")
    (gone, status) = one_pass()
    assert gone.startswith("gone") and status.startswith("pass 4: nothing new: 0 checkpoints")


def _signal_after_first(lines: list[str]) -> None:
    lines.append("x")
    if len(lines) == 1:
        os.kill(os.getpid(), signal.SIGTERM)


def test_sigterm_between_checkpoints_stops_the_pass_and_keeps_what_was_recorded(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "a")
    (_place(shallow_checkpoint, tree / "b") / "notes.txt").write_text("another checkpoint id")
    heard: list[str] = []
    before = signal.getsignal(signal.SIGTERM)  # not always SIG_DFL: a Ray test earlier installs its own
    with pytest.raises(PassInterrupted) as stopped:
        reevaluate(lake_copy, tree, options=QUICK, log=lambda line: _signal_after_first(heard))
    assert str(stopped.value).startswith("SIGTERM: the pass stopped after 1 of 2 new checkpoints")
    assert signal.getsignal(signal.SIGTERM) is before  # the handlers are given back
    registry = read_registry(Lake(lake_copy))
    assert [r.status for r in registry.values()] == [EVALUATED]
    assert not (tree / "leaderboard.html").exists()
    runs = set(read_result(Lake(lake_copy), "evaluations").column("run_id").to_pylist())
    assert runs == {next(iter(registry.values())).run_id}  # no evaluation without its record
    rest = reevaluate(lake_copy, tree, options=QUICK)
    assert len(rest.new) == 1 and rest.rebuilt and (tree / "leaderboard.html").exists()


def test_sigterm_while_a_checkpoint_is_recorded_waits_for_its_record(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "a")
    (_place(shallow_checkpoint, tree / "b") / "notes.txt").write_text("another checkpoint id")
    write = reeval_job.record  # type: ignore[attr-defined]

    def record_on_sigterm(lake: Lake, records: list[CheckpointRecord]) -> None:
        os.kill(os.getpid(), signal.SIGTERM)  # arrives between the evaluation and its registry row
        write(lake, records)

    monkeypatch.setattr(reeval_job, "record", record_on_sigterm)
    with pytest.raises(PassInterrupted, match="after 1 of 2"):
        reevaluate(lake_copy, tree, options=QUICK)
    (entry,) = read_registry(Lake(lake_copy)).values()
    assert entry.status == EVALUATED and entry.run_id


def test_a_forked_worker_dies_of_sigterm_as_it_would_without_the_guard() -> None:
    with stoppable():
        pid = os.fork()
        if pid == 0:  # a scoring worker forked during a pass
            try:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(10)
            finally:
                os._exit(0)  # reached only if the signal became an exception in the worker
        _, status = os.waitpid(pid, 0)
    assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGTERM


def _hold_lake(lake: str, held: Event, release: Event) -> None:
    from pathlib import Path

    with lake_lock(Path(lake), "pickeval features"):
        held.set()
        release.wait(60)


def test_a_locked_lake_skips_the_pass_and_condemns_no_checkpoint(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    context = multiprocessing.get_context("fork")
    held, release = context.Event(), context.Event()
    other = context.Process(target=_hold_lake, args=(str(lake_copy), held, release))
    other.start()
    try:
        assert held.wait(30)
        result = runner.invoke(app, ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree)])
        assert result.exit_code == EXIT_LOCKED, result.output
        assert "locked by pickeval features" in result.output and "this pass is skipped" in result.output
        assert not read_registry(Lake(lake_copy))
    finally:
        release.set()
        other.join(30)
    after = reevaluate(lake_copy, tree, options=QUICK)
    assert [o.status for o in after.new] == [EVALUATED]


def test_a_split_with_no_test_picks_refuses_the_pass_and_records_nothing(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    make_split(Lake(lake_copy), name="no-test", rule=SplitRule(train=0.8, validation=0.2, test=0.0))
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    with pytest.raises(ConfigError, match="'no-test': its test role holds 0 picks"):
        reevaluate(lake_copy, tree, split="no-test", options=QUICK)
    assert not read_registry(Lake(lake_copy))
    assert [o.status for o in reevaluate(lake_copy, tree, split="default", options=QUICK).new] == [EVALUATED]


def test_a_damaged_lake_file_defers_the_checkpoint_to_the_next_pass(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    features = sorted((lake_copy / "features").rglob("*.parquet"))
    kept = {path: path.read_bytes() for path in features}
    for path in features:
        path.write_bytes(b"not parquet" + kept[path][-64:])
    broken = reevaluate(lake_copy, tree, options=QUICK)
    (outcome,) = broken.outcomes
    assert outcome.status == DEFERRED and broken.exit_code == EXIT_FAILED
    assert "lake-side, not held against the checkpoint" in outcome.line()
    assert not read_registry(Lake(lake_copy))  # nothing recorded against it
    for path, data in kept.items():
        path.write_bytes(data)
    fixed = reevaluate(lake_copy, tree, options=QUICK)
    assert [o.status for o in fixed.new] == [EVALUATED] and fixed.exit_code == EXIT_OK


def test_retry_failed_evaluates_a_checkpoint_an_earlier_pass_failed(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    good = _place(shallow_checkpoint, tree / "good")
    now = datetime.now(UTC)
    # What an earlier pickeval recorded when the lake was locked under it.
    verdict = CheckpointRecord(folder_digest(good), str(good), now, now, FAILED, error="the lake is locked")
    with lake_lock(lake_copy, "test"):
        record(Lake(lake_copy), [verdict])
    assert not reevaluate(lake_copy, tree, options=QUICK).new  # failed until its files change...
    args = ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree), "--replicates", "50"]
    retried = runner.invoke(app, [*args, "--retry-failed"])  # ...or until asked
    assert retried.exit_code == EXIT_OK, retried.output
    assert retried.output.startswith("evaluated")
    assert [r.status for r in read_registry(Lake(lake_copy)).values()] == [EVALUATED]


def test_leaderboard_out_inside_a_checkpoint_and_endless_intervals_are_refused(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    good = _place(shallow_checkpoint, tree / "good")
    inside = runner.invoke(
        app, ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree), "--out", str(good / "board")]
    )
    assert inside.exit_code == EXIT_USAGE and "inside the checkpoint folder" in inside.output
    for interval in ("nan", "inf", "-5m", "0"):
        args = [
            "reeval",
            "--lake",
            str(lake_copy),
            "--checkpoints",
            str(tree),
            "--watch",
            "--interval",
            interval,
        ]
        refused = runner.invoke(app, args)
        assert refused.exit_code == EXIT_USAGE, (interval, refused.output)
        assert f"--interval {interval!r}" in refused.output


def test_the_result_of_a_pass_is_what_the_lines_and_json_say(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    result: ReevalResult = reevaluate(lake_copy, tree, options=QUICK)
    payload = result.to_json()
    assert payload["summary"] == result.summary() == result.lines()[1]
    assert payload["checkpoints"][0]["paths"] == [str(tree / "good")]


def test_sigterm_to_a_watching_command_ends_it_with_one_line_and_exit_130(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    command = [sys.executable, "-m", "pickeval.cli", "reeval", "--lake", str(lake_copy)]
    command += ["--checkpoints", str(tree), "--replicates", "50", "--watch", "--interval", "1h"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) as job:
        assert job.stdout is not None
        lines = []
        for line in job.stdout:  # wait for the first pass to end
            lines.append(line)
            if " pass 1: " in line:
                break
        job.send_signal(signal.SIGTERM)
        _, err = job.communicate(timeout=60)
    assert job.returncode == EXIT_INTERRUPTED, (lines, err)
    assert err.strip().splitlines() == [
        "error: SIGTERM: stopped after 1 complete passes; nothing was being written"
    ]
    assert any(" evaluated " in line for line in lines)
