"""Runs of one cell with different seeds are different picks: their lakes share no pick or scene id, so
a model trained on one run is evaluated on another; a run of the same seed is the same picks, and the
overlap rule still refuses a model scored on them."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import pytest

from pickeval.evaluate.overlap import TrainTestOverlapError, check_overlap
from pickeval.ingest import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.models.contract import ModelInfo
from pickeval.models.training_picks import TrainingPicks
from pickeval.sim.cell import ATTEMPTS_PER_RUN, PickCell, first_attempt_id
from pickeval.sim.config import CellConfig
from pickeval.sim.logwriter import write_cell_log
from pickeval.splits import SplitRule, make_split, read_split

if TYPE_CHECKING:
    from pathlib import Path

SCENES = 8


def _lake(root: Path, name: str, seed: int) -> Lake:
    """``SCENES`` scenes of one cell run with ``seed``, written as logs and ingested into a new lake."""
    cfg = replace(CellConfig(cell_id="cell-run"), seed=seed)
    write_cell_log(PickCell(cfg, render_colour=False).run(SCENES), root / name / "logs", config=cfg)
    ingest([root / name / "logs"], root / name / "lake", options=IngestOptions(workers=1))
    return Lake(root / name / "lake")


def _ids(lake: Lake, table: str, column: str) -> set[str]:
    return {str(v) for v in lake.table(table, columns=[column]).column(column).to_pylist()}


def test_each_seed_counts_its_attempts_in_a_block_of_its_own() -> None:
    assert first_attempt_id(0) == 1  # seed 0's ids are those the cell always wrote
    assert first_attempt_id(22) == 22 * ATTEMPTS_PER_RUN + 1
    # the last id of the highest block is the largest the lake's int64 column holds
    assert first_attempt_id(2**31 - 1) + ATTEMPTS_PER_RUN - 2 == 2**63 - 1
    ids = [s.attempt_id for s in PickCell(replace(CellConfig(), seed=5), render_colour=False).run(4)]
    assert ids == [first_attempt_id(5) + k for k in range(4)]


@pytest.mark.slow
def test_lakes_of_two_seeds_share_no_pick_and_the_same_seed_is_still_refused(tmp_path: Path) -> None:
    trained, other, again = _lake(tmp_path, "a", 9001), _lake(tmp_path, "b", 22), _lake(tmp_path, "c", 9001)
    assert not _ids(trained, "picks", "pick_id") & _ids(other, "picks", "pick_id")
    assert not _ids(trained, "scenes", "scene_id") & _ids(other, "scenes", "scene_id")
    assert _ids(trained, "picks", "pick_id") == _ids(again, "picks", "pick_id")
    # A model's training picks are the train and validation roles of a split of its lake.
    make_split(trained, name="default", rule=SplitRule(train=0.6, validation=0.2, test=0.2))
    roles = {r: _ids_of_role(trained, r) for r in ("train", "validation")}
    model = (
        ModelInfo(model_id="m" * 64, name="shallow", kind="shallow", score_kind="probability"),
        TrainingPicks(train=frozenset(roles["train"]), validation=frozenset(roles["validation"])),
    )
    evaluated = sorted(_ids(other, "picks", "pick_id"))
    (clean,) = check_overlap([model], evaluated, role="all", allow_overlap=False)
    assert clean.n_seen == 0 and clean.n_evaluated == SCENES
    with pytest.raises(TrainTestOverlapError, match=r"saw \d+ of the 8 all picks in training"):
        check_overlap([model], sorted(_ids(again, "picks", "pick_id")), role="all", allow_overlap=False)


def _ids_of_role(lake: Lake, role: str) -> set[str]:
    return {str(p) for p in read_split(lake, "default", role=role).column("pick_id").to_pylist()}
