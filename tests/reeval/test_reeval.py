"""Scheduled re-evaluation: a new checkpoint is evaluated once, a second pass does nothing, a
concurrent pass is refused by the lock, broken checkpoints are recorded as failed while a good one
is evaluated, and the leaderboard lists them all."""

from __future__ import annotations

import json
import multiprocessing
import shutil
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.engine import ray_available
from pickeval.errors import EXIT_FAILED, EXIT_LOCKED, EXIT_OK
from pickeval.evaluate import EvaluationOptions
from pickeval.features.registry import FEATURE_SET_VERSION
from pickeval.lake import Lake
from pickeval.lake.lock import lake_lock
from pickeval.lake.results import read_result
from pickeval.models.checkpoint import read_checkpoint, write_checkpoint
from pickeval.models.contract import ModelInfo
from pickeval.reeval import (
    EVALUATED,
    FAILED,
    REEVAL_LOCK,
    check_scores,
    find_checkpoints,
    folder_digest,
    read_registry,
    reevaluate,
    watch,
)
from pickeval.sql import connect_sql
from tests.support.browser import chromium_path, open_page

if TYPE_CHECKING:
    from multiprocessing.synchronize import Event
    from pathlib import Path

    from pickeval.reeval import ReevalResult

runner = CliRunner()
QUICK = EvaluationOptions(n_replicates=50)


def _files(lake: Path) -> list[str]:
    return sorted(str(p.relative_to(lake)) for p in lake.rglob("*.parquet"))


def _place(checkpoint: Path, at: Path) -> Path:
    shutil.copytree(checkpoint, at)
    return at


def test_a_new_checkpoint_is_evaluated_once_and_a_second_pass_is_a_no_op(
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    tree = tmp_path / "checkpoints"
    good = _place(shallow_checkpoint, tree / "2026-03" / "shallow")
    lines: list[str] = []
    first = reevaluate(lake_copy, tree, options=QUICK, log=lines.append)
    assert first.exit_code == EXIT_OK and first.split == "default"
    assert len(first.new) == 1 and first.new[0].record.status == EVALUATED
    assert len(lines) == 1 and lines[0].startswith("evaluated") and "AUC" in lines[0]
    registry = read_registry(Lake(lake_copy))
    (entry,) = registry.values()
    assert entry.checkpoint_id == folder_digest(good) and entry.model_id == read_checkpoint(good).content_hash
    assert connect_sql(lake_copy).sql("SELECT status, kind FROM checkpoints").fetchall() == [
        (EVALUATED, "shallow")
    ]
    runs = read_result(Lake(lake_copy), "evaluations")
    assert set(runs.column("run_id").to_pylist()) == {entry.run_id}
    assert {p.name for p in first.leaderboard} == {"leaderboard.html", "leaderboard.md"}
    assert all(p.parent == tree for p in first.leaderboard)
    files = _files(lake_copy)
    second = reevaluate(lake_copy, tree, options=QUICK)
    assert second.exit_code == EXIT_OK and not second.new
    assert any(line.startswith("nothing new") for line in second.lines())
    assert _files(lake_copy) == files  # nothing written
    # The same checkpoint copied elsewhere is the same checkpoint.
    _place(good, tmp_path / "checkpoints" / "copy")
    assert not reevaluate(lake_copy, tree, options=QUICK).new


def test_pointed_at_one_checkpoint_the_leaderboard_goes_beside_it(
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    single = _place(shallow_checkpoint, tmp_path / "only")
    first = reevaluate(lake_copy, single, options=QUICK)
    assert len(first.new) == 1 and {p.parent for p in first.leaderboard} == {tmp_path}
    assert folder_digest(single) == first.new[0].record.checkpoint_id  # its files untouched
    assert not reevaluate(lake_copy, single, options=QUICK).new


def _break_weights(folder: Path) -> None:
    weights = folder / "model.json"
    weights.write_bytes(weights.read_bytes()[:-10])


def _other_feature_set(folder: Path) -> None:
    """A checkpoint whose hashes agree, trained on a feature set this pickeval does not compute."""
    meta = read_checkpoint(folder)
    (folder / "pickeval-model.json").unlink()
    write_checkpoint(folder, replace(meta, feature_set_version=FEATURE_SET_VERSION + 1), ["model.json"])


def test_broken_checkpoints_fail_alone_and_the_leaderboard_lists_every_one(
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    _break_weights(_place(shallow_checkpoint, tree / "changed-weights"))
    _other_feature_set(_place(shallow_checkpoint, tree / "old-features"))
    garbage = tree / "garbage"
    garbage.mkdir()
    (garbage / "pickeval-model.json").write_text("{not json")
    result = reevaluate(lake_copy, tree, options=QUICK)
    assert result.exit_code == EXIT_FAILED
    by_path = {o.record.path.rsplit("/", 1)[-1]: o.record for o in result.outcomes}
    assert by_path["good"].status == EVALUATED and by_path["good"].run_id
    assert "sha256 differs" in by_path["changed-weights"].error
    assert "feature set" in by_path["old-features"].error
    assert "cannot be read as JSON" in by_path["garbage"].error
    assert {by_path[k].status for k in ("changed-weights", "old-features", "garbage")} == {FAILED}
    # what the metadata file says is kept where it can be read, so the leaderboard names the model
    assert by_path["changed-weights"].kind == "shallow" and by_path["garbage"].kind == ""
    registry = read_registry(Lake(lake_copy))
    assert {r.status for r in registry.values()} == {EVALUATED, FAILED} and len(registry) == 4
    markdown = (tree / "leaderboard.md").read_text()
    rows = [line for line in markdown.splitlines() if "| failed |" in line or "| evaluated |" in line]
    assert len(rows) == 4 and sum("| failed |" in r for r in rows) == 3
    assert sum("★ best" in r for r in rows) == 1 and "sha256 differs" in markdown
    html = (tree / "leaderboard.html").read_text()
    assert html.count('<tr class="failed">') == 3 and html.count('<tr class="best">') == 1
    if chromium_path() is not None:  # the page in a browser: its figure loads, nothing logged as an error
        check = open_page(tree / "leaderboard.html")
        assert len(check.images) == 1 and check.images_loaded and check.errors == []
    # Failed checkpoints are not retried: their files have not changed.
    again = reevaluate(lake_copy, tree, options=QUICK)
    assert again.exit_code == EXIT_OK and not again.new


def _hold_lock(lake: str, held: Event, release: Event) -> None:
    from pathlib import Path

    with lake_lock(Path(lake), "pickeval reeval", name=REEVAL_LOCK):
        held.set()
        release.wait(60)


def test_a_concurrent_pass_is_refused_by_the_lock(
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "shallow")
    context = multiprocessing.get_context("fork")
    held, release = context.Event(), context.Event()
    other = context.Process(target=_hold_lock, args=(str(lake_copy), held, release))
    other.start()
    try:
        assert held.wait(30)
        result = runner.invoke(app, ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree)])
        assert result.exit_code == EXIT_LOCKED, result.output
        assert "locked by pickeval reeval" in result.output
        assert not read_registry(Lake(lake_copy))  # nothing recorded by the refused pass
    finally:
        release.set()
        other.join(30)
    # Released, the next pass runs; --json gives one object per pass.
    done = runner.invoke(
        app, ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree), "--json", "--replicates", "50"]
    )
    assert done.exit_code == EXIT_OK, done.output
    payload = json.loads(done.stdout)
    assert payload["nothing_new"] is False and payload["checkpoints"][0]["status"] == EVALUATED


def test_scores_that_cannot_be_stored_are_named() -> None:
    info = ModelInfo("abc", "shallow", "shallow", "probability")
    asked = ["a", "b", "c"]
    assert check_scores(info, asked, ["a", "b"], np.array([0.2, 0.9])) == ""
    assert "NaN" in check_scores(info, asked, ["a", "b"], np.array([0.2, np.nan]))
    assert "wrong shapes" in check_scores(info, asked, ["a", "b"], np.array([[0.2, 0.3]]))
    assert "wrong shapes" in check_scores(info, asked, ["a", "b"], np.array([0.2, 0.3, 0.4]))
    assert "outside [0, 1]" in check_scores(info, asked, ["a"], np.array([1.5]))
    assert "not asked" in check_scores(info, asked, ["a", "z"], np.array([0.1, 0.2]))
    assert "scored none" in check_scores(info, asked, [], np.array([]))
    ranking = ModelInfo("picker", "picker", "picker", "ranking")
    assert check_scores(ranking, asked, ["a"], np.array([7.0])) == ""


def test_checkpoints_are_found_anywhere_in_the_tree_and_named_by_content(
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    a = _place(shallow_checkpoint, tmp_path / "runs" / "a")
    b = _place(shallow_checkpoint, tmp_path / "runs" / "deeper" / "b")
    _place(shallow_checkpoint, tmp_path / "runs" / ".trash" / "c")  # hidden folders are skipped
    (tmp_path / "runs" / "unfinished").mkdir()  # no metadata file: not (yet) a checkpoint
    found = find_checkpoints(tmp_path / "runs")
    assert [f.path for f in found] == [a, b]
    assert found[0].checkpoint_id == found[1].checkpoint_id
    (b / "notes.txt").write_text("tuned by hand")
    assert folder_digest(b) != folder_digest(a)


def test_watch_runs_passes_and_the_command_checks_its_options(
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "shallow")
    passes: list[ReevalResult] = []
    watch(lake_copy, tree, interval_s=0.01, passes=2, on_pass=passes.append, options=QUICK)
    assert [len(p.new) for p in passes] == [1, 0]
    bad = runner.invoke(
        app, ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree), "--watch", "--interval", "soon"]
    )
    assert bad.exit_code == 2 and "--interval 'soon'" in bad.output
    missing = runner.invoke(
        app, ["reeval", "--lake", str(lake_copy), "--checkpoints", str(tree), "--split", "other"]
    )
    assert missing.exit_code == 2 and "no such split" in missing.output


@pytest.mark.slow
@pytest.mark.skipif(not ray_available(), reason="Ray is not installed (pip install 'pickeval[ray]')")
def test_with_ray_the_checkpoints_are_scored_as_ray_tasks(
    lake_copy: Path,
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    tree = tmp_path / "checkpoints"
    _place(shallow_checkpoint, tree / "good")
    _break_weights(_place(shallow_checkpoint, tree / "broken"))
    result = reevaluate(lake_copy, tree, engine="ray", workers=2, options=QUICK)
    statuses = {o.record.path.rsplit("/", 1)[-1]: o.record.status for o in result.outcomes}
    assert statuses == {"good": EVALUATED, "broken": FAILED}
    local = tmp_path / "local-lake"
    shutil.copytree(
        lake_copy, local, ignore=shutil.ignore_patterns("checkpoints", "evaluations", "predictions")
    )
    alone = reevaluate(local, tree, options=QUICK, out=tmp_path / "board")
    ray_run = next(o.record.run_id for o in result.outcomes if o.record.status == EVALUATED)
    assert next(o.record.run_id for o in alone.outcomes if o.record.status == EVALUATED) == ray_run
