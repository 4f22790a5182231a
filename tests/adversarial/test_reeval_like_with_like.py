"""Issue 20, N6 and N22: re-evaluation compares like with like.

N6: the lake grows and the split is extended, so the frozen test set changes; the same weights scored
on 39 picks and on 68 gave two AUCs and the later one was starred over the earlier. Every evaluation
now records its test set: a checkpoint evaluated on another is evaluated again on the current one, and
one no longer in the tree is shown under its own test set, never compared or starred.
N22: after `pickeval lake repair` sets aside an evaluations file, the checkpoint's run is redone on
the next pass instead of leaving an empty leaderboard row for ever.
"""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from pickeval.evaluate import EvaluationOptions
from pickeval.lake import Lake
from pickeval.lake.check import repair_lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.reeval import EVALUATED, pick_set_digest, read_registry, read_standings, reevaluate
from pickeval.splits import read_split
from tests.support.model_lake import COPIED, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

QUICK = EvaluationOptions(n_replicates=50)


def _half_split(sim_lake: Path, out: Path) -> tuple[Path, pa.Table]:
    """A lake whose split ``default`` lacks a third of its test scenes (the lake before it grew), and
    the split rows of those scenes (what extending the split adds). The scenes held back are ones
    whose picks all succeeded, so the earlier test set keeps every failure and stays evaluable."""
    lake = copy_lake(sim_lake, out, tables=COPIED)
    rows = read_result(Lake(sim_lake), "splits").filter(pc.field("split") == "default")
    picks = Lake(sim_lake).table("picks", columns=["pick_id", "label"])
    label = dict(zip(picks.column("pick_id").to_pylist(), picks.column("label").to_pylist(), strict=True))
    scenes: dict[str, bool] = {}
    for pick, scene, role in zip(
        *(rows.column(c).to_pylist() for c in ("pick_id", "scene_id", "role")), strict=True
    ):
        if role == "test":
            scenes[scene] = scenes.get(scene, True) and bool(label[pick])
    held = sorted(scene for scene, succeeded in scenes.items() if succeeded)[: len(scenes) // 3]
    later = pc.is_in(rows["scene_id"], pa.array(held, pa.string()))
    with Lake(lake).lock("test: the split before the lake grew"):
        write_partitioned(
            Lake(lake), "splits", rows.filter(pc.invert(later)), prefix="split-default", key="pick_id"
        )
    return lake, rows.filter(later)


def _copy_with_note(checkpoint: Path, at: Path, note: str) -> Path:
    """The same weights under another checkpoint id (one more file in the folder)."""
    shutil.copytree(checkpoint, at)
    (at / "NOTES.txt").write_text(note)
    return at


def test_the_same_weights_are_compared_on_one_test_set_and_never_starred_over_themselves(
    sim_lake: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    lake, later = _half_split(sim_lake, tmp_path / "lake")
    tree = tmp_path / "checkpoints"
    _copy_with_note(shallow_checkpoint, tree / "a", "kept")
    gone = _copy_with_note(shallow_checkpoint, tree / "b", "removed before the split grows")
    first = reevaluate(lake, tree, options=QUICK, settle_s=0)
    assert [o.status for o in first.new] == [EVALUATED, EVALUATED]
    small = {s.test_picks for s in first.standings}
    shutil.rmtree(gone)
    with Lake(lake).lock("test: the split extended"):
        write_partitioned(Lake(lake), "splits", later, prefix="split-default-more", key="pick_id")
    test_ids = read_split(Lake(lake), "default", role="test").column("pick_id").to_pylist()
    _copy_with_note(shallow_checkpoint, tree / "c", "added after the split grew")
    second = reevaluate(lake, tree, options=QUICK, settle_s=0)
    by_name = {o.record.path.rsplit("/", 1)[-1]: o for o in second.outcomes}
    assert {k: o.status for k, o in by_name.items()} == {"a": EVALUATED, "c": EVALUATED}
    assert by_name["a"].new and "again: the test set changed" in by_name["a"].line()
    standings = {s.path.rsplit("/", 1)[-1]: s for s in read_standings(Lake(lake))}
    a, b, c = standings["a"], standings["b"], standings["c"]
    assert a.test_set == c.test_set == pick_set_digest(test_ids) != b.test_set
    assert a.comparable and c.comparable and not b.comparable and not b.best
    assert a.auc == c.auc and a.test_picks == c.test_picks and {b.test_picks} == small
    assert (a.test_picks or 0) > (b.test_picks or 0)
    markdown = (tree / "leaderboard.md").read_text()
    (row_b,) = [line for line in markdown.splitlines() if f"{b.checkpoint_id[:8]} |" in line]
    assert "another test set: not compared" in row_b and "★" not in row_b
    assert not reevaluate(lake, tree, options=QUICK, settle_s=0).new  # settled: the next pass is quiet


def test_a_registry_written_before_test_sets_were_recorded_is_read_and_evaluated_again_once(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    shutil.copytree(shallow_checkpoint, tree / "good")
    assert [o.status for o in reevaluate(lake_copy, tree, options=QUICK, settle_s=0).new] == [EVALUATED]
    for path in (lake_copy / "checkpoints").rglob("*.parquet"):  # as the earlier pickeval wrote them
        table = pq.read_table(path)
        pq.write_table(table.drop_columns(["test_set", "test_picks"]), path)
    (old,) = read_registry(Lake(lake_copy)).values()
    assert old.status == EVALUATED and old.test_set == ""
    again = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    assert [o.note for o in again.new] == ["again: its test set was not recorded"]
    assert not reevaluate(lake_copy, tree, options=QUICK, settle_s=0).new


def test_an_evaluation_set_aside_by_lake_repair_is_redone_next_pass(
    lake_copy: Path, shallow_checkpoint: Path, tmp_path: Path
) -> None:
    tree = tmp_path / "checkpoints"
    shutil.copytree(shallow_checkpoint, tree / "good")
    first = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    (done,) = first.new
    for path in (lake_copy / "evaluations").rglob("*.parquet"):
        path.write_bytes(b"damaged" + path.read_bytes()[-32:])
    with Lake(lake_copy).lock("test: lake repair"):
        report = repair_lake(lake_copy)
    assert report.moved and not read_result(Lake(lake_copy), "evaluations").num_rows
    second = reevaluate(lake_copy, tree, options=QUICK, settle_s=0)
    (redone,) = second.new
    assert redone.status == EVALUATED and redone.record.run_id == done.record.run_id
    assert redone.note.startswith("again: its stored evaluation") and redone.auc == done.auc
    (standing,) = second.standings
    assert standing.auc == done.auc and standing.best == first.standings[0].best
    row = next(line for line in (tree / "leaderboard.md").read_text().splitlines() if "| evaluated |" in line)
    assert f"{done.auc:.3f}" in row
    assert not reevaluate(lake_copy, tree, options=QUICK, settle_s=0).new
