"""Issue 19, case 1: a model evaluated on another lake that shares its pick ids.

Two lakes simulated with the same seed share their pick ids (here: a copy of the base lake, split
anew), so the test picks of the second lake's split hold picks the model was fitted and early-stopped
on. Every path refuses it with one line, or, when the overlap is allowed, says so first.
"""

from __future__ import annotations

import json
import shutil
from typing import TYPE_CHECKING

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import EXIT_FAILED, EXIT_USAGE, ModelError
from pickeval.evaluate import EvaluationOptions, TrainTestOverlapError, evaluate_models
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.models.checkpoint import read_checkpoint, read_checkpoint_training_picks, write_checkpoint
from pickeval.models.training_picks import TRAINING_PICKS_FILE
from pickeval.reeval import FAILED, read_registry, reevaluate
from pickeval.splits import SplitRule, make_split, read_split
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()
QUICK = EvaluationOptions(n_replicates=50)
OTHER = "resplit"


def _other_lake(sim_lake: Path, out: Path) -> tuple[Path, set[str]]:
    """A lake sharing the base lake's pick ids, split with another salt; its test pick ids."""
    lake = copy_lake(sim_lake, out, tables=COPIED)
    make_split(
        Lake(lake), name=OTHER, rule=SplitRule(salt="another lake", train=0.2, validation=0.2, test=0.6)
    )
    test = read_split(Lake(lake), OTHER, role="test").column("pick_id").to_pylist()
    return lake, {str(p) for p in test}


def _seen(checkpoint: Path, test: set[str]) -> tuple[int, int]:
    training = read_checkpoint_training_picks(checkpoint)
    return len(training.train & test), len(training.validation & test)


def test_a_model_evaluated_on_a_lake_sharing_its_pick_ids_is_refused_or_flagged(
    sim_lake: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    lake, test = _other_lake(sim_lake, tmp_path / "other")
    fitted, stopped = _seen(shallow_checkpoint, test)
    assert fitted > 0 and stopped > 0  # the case: most test picks were trained on
    sentence = (
        f"saw {fitted + stopped} of the {len(test)} test picks in training "
        f"({fitted} fitted, {stopped} early-stopping)"
    )
    args = ["evaluate", "--lake", str(lake), "--models", str(shallow_checkpoint), "--split", OTHER]
    refused = runner.invoke(app, [*args, "--replicates", "50"])
    assert refused.exit_code == EXIT_USAGE, refused.output
    assert sentence in refused.output and "--allow-overlap" in refused.output
    assert len(refused.output.strip().splitlines()) == 1
    # refused before anything was scored or stored
    assert read_result(Lake(lake), "evaluations").num_rows == 0
    assert read_result(Lake(lake), "predictions").num_rows == 0

    allowed = runner.invoke(app, [*args, "--replicates", "50", "--allow-overlap"])
    assert allowed.exit_code == 0, allowed.output
    first = allowed.stdout.splitlines()[0]  # the summary's first line (progress goes to stderr)
    assert first.startswith("warning: OVERLAP: model shallow") and "optimistic" in first
    as_json = json.loads(
        runner.invoke(app, [*args, "--replicates", "50", "--allow-overlap", "--json"]).stdout
    )
    (overlap,) = as_json["overlap"]
    assert (overlap["n_fitted"], overlap["n_early_stopping"]) == (fitted, stopped)
    assert as_json["warnings"][0].startswith("OVERLAP:")
    stored = read_result(Lake(lake), "evaluations").to_pylist()
    model_id = read_checkpoint(shallow_checkpoint).content_hash
    seen = {
        r["value"] for r in stored if r["metric"] == "training_overlap.seen" and r["model_id"] == model_id
    }
    assert seen == {float(fitted + stopped)}

    report = ["report", "--lake", str(lake), "--models", str(shallow_checkpoint), "--split", OTHER]
    out = tmp_path / "report.html"
    no = runner.invoke(app, [*report, "--out", str(out)])
    assert no.exit_code == EXIT_USAGE and "--allow-overlap" in no.output and not out.exists()
    yes = runner.invoke(app, [*report, "--out", str(out), "--allow-overlap"])
    assert yes.exit_code == 0, yes.output
    headline = yes.stdout.splitlines()[1]  # after "report: PATH" (progress goes to stderr)
    assert "OVERLAP: model shallow" in headline and sentence in headline
    assert "OVERLAP: model shallow" in out.read_text()


def test_the_library_refuses_the_same_way(sim_lake: Path, shallow_checkpoint: Path, tmp_path: Path) -> None:
    lake, test = _other_lake(sim_lake, tmp_path / "other")
    fitted, stopped = _seen(shallow_checkpoint, test)
    with pytest.raises(TrainTestOverlapError, match=rf"\({fitted} fitted, {stopped} early-stopping\)") as err:
        evaluate_models(lake, [shallow_checkpoint], split=OTHER, options=QUICK)
    assert err.value.overlaps[0].n_seen == fitted + stopped
    # the built-ins learned from no picks: evaluated on the same split without a word about overlap
    run = evaluate_models(lake, ["oracle"], split=OTHER, options=QUICK)
    assert not run.overlaps and not any("OVERLAP" in w for w in run.warnings)


def test_reeval_records_a_model_trained_on_the_frozen_test_picks_as_not_comparable(
    sim_lake: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    """Issue 20, N5: never evaluated on the frozen test picks it learned from, never starred."""
    lake, test = _other_lake(sim_lake, tmp_path / "other")
    fitted, stopped = _seen(shallow_checkpoint, test)
    tree = tmp_path / "checkpoints"
    shutil.copytree(shallow_checkpoint, tree / "shallow")
    result = reevaluate(lake, tree, split=OTHER, options=QUICK)
    assert result.exit_code == EXIT_FAILED
    (record,) = read_registry(Lake(lake)).values()
    assert record.status == FAILED and not record.run_id
    assert record.error.startswith("not comparable: model shallow")
    assert f"({fitted} fitted, {stopped} early-stopping)" in record.error
    assert read_result(Lake(lake), "evaluations").num_rows == 0
    board = (tree / "leaderboard.md").read_text()
    assert "not comparable" in board and "★ best" not in board


def _without_training_picks(checkpoint: Path, out: Path) -> Path:
    """The checkpoint as a pickeval before training picks were recorded wrote it."""
    shutil.copytree(checkpoint, out)
    (out / TRAINING_PICKS_FILE).unlink()
    meta = read_checkpoint(checkpoint)
    files = {k: v for k, v in meta.files.items() if k != TRAINING_PICKS_FILE}
    write_checkpoint(out, type(meta)(**{**meta.__dict__, "files": files}), list(files))
    return out


def test_a_checkpoint_that_recorded_no_training_picks_is_evaluated_with_a_loud_warning(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    old = _without_training_picks(shallow_checkpoint, tmp_path / "old")
    assert not read_checkpoint_training_picks(old).known
    run = evaluate_models(lake_copy, [old], options=QUICK)
    assert any("UNKNOWN" in w and "records no training picks" in w for w in run.warnings)
    assert [o.known for o in run.overlaps] == [False]
    assert run.metric(run.models[1].model_id, "training_overlap.seen").method == "unknown"
    assert any("UNKNOWN" in line for line in run.summary_lines())


def test_changed_training_picks_refuse_the_checkpoint(shallow_checkpoint: Path, tmp_path: Path) -> None:
    changed = tmp_path / "changed"
    shutil.copytree(shallow_checkpoint, changed)
    picks = pq.read_table(changed / TRAINING_PICKS_FILE)
    assert picks.num_rows > 10
    pq.write_table(picks.slice(10), changed / TRAINING_PICKS_FILE)  # hide ten training picks
    with pytest.raises(ModelError, match=r"training-picks\.parquet: its sha256 differs"):
        read_checkpoint(changed)
