"""The per-candidate truth travels from the cell's ``CandidateTruth`` into the lake's ``candidate_truth``:
one row per candidate, the executed one equal to its ``sim_truth``, orphans quarantined; never a model
input."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import DecodeError, ModelError
from pickeval.ingest import IngestOptions, ingest
from pickeval.ingest import quarantine as q
from pickeval.ingest.candidate_truth import PROBABILITY_COLUMNS, CandidateTruthLinker, truth_rows
from pickeval.ingest.picks import SceneKey
from pickeval.lake import Lake
from pickeval.models.contract import check_inputs
from pickeval.schemas.lake import CANDIDATE_TRUTH, CANDIDATES
from pickeval.sim.cell import PickCell
from pickeval.sim.config import CellConfig
from pickeval.sim.logwriter import write_cell_log

if TYPE_CHECKING:
    from pathlib import Path


def _lake(tmp_path: Path, *, candidate_truth: bool, scenes: int = 6) -> Lake:
    cfg = replace(CellConfig(cell_id="cell-c", seed=7), policy="random", candidate_truth=candidate_truth)
    write_cell_log(PickCell(cfg, render_colour=False).run(scenes), tmp_path / "logs", config=cfg)
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    return Lake(tmp_path / "lake")


def test_every_candidate_gets_a_row_and_the_executed_one_equals_its_sim_truth(tmp_path: Path) -> None:
    lake = _lake(tmp_path, candidate_truth=True)
    truth = lake.table("candidate_truth").to_pylist()
    candidates = lake.table("candidates", columns=["scene_id", "candidate_index"]).to_pylist()
    keys = {(r["scene_id"], r["candidate_index"]) for r in truth}
    assert len(truth) == len(keys) == len(candidates)
    assert keys == {(r["scene_id"], r["candidate_index"]) for r in candidates}
    assert (
        lake.table("candidate_truth").schema.field("candidate_index").type
        == CANDIDATES.field("candidate_index").type
    )
    for row in truth:
        total = row["p_success"] + sum(row[c] for c in PROBABILITY_COLUMNS[1:])
        assert total == pytest.approx(1.0, abs=1e-5)
    by_key = {(r["scene_id"], r["candidate_index"]): r for r in truth}
    picks = lake.table("picks", columns=["pick_id", "scene_id", "candidate_index"]).to_pylist()
    sim = {
        r["pick_id"]: r["p_success"]
        for r in lake.table("sim_truth", columns=["pick_id", "p_success"]).to_pylist()
    }
    assert len(picks) == 6
    for pick in picks:
        assert by_key[(pick["scene_id"], pick["candidate_index"])]["p_success"] == sim[pick["pick_id"]]
    assert lake.table("quarantine").num_rows == 0


def test_a_log_without_the_truth_has_no_topic_and_no_rows(tmp_path: Path) -> None:
    lake = _lake(tmp_path, candidate_truth=False, scenes=3)
    assert lake.table("candidate_truth").num_rows == 0
    assert lake.table("picks").num_rows == 3


def test_simulate_logs_the_truth_on_request(tmp_path: Path) -> None:
    base = ["simulate", "--config", "item-cell.toml", "--scenes", "2", "--seed", "4"]
    done = CliRunner().invoke(app, [*base, "--out", str(tmp_path / "logs"), "--candidate-truth"])
    assert done.exit_code == 0, done.output
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    lake = Lake(tmp_path / "lake")
    assert lake.table("candidate_truth").num_rows == lake.table("candidates").num_rows > 0


def _message(stamp: int, *, index: list[int], p: list[float], cell: str = "cell-c") -> dict[str, Any]:
    time = {"sec": stamp // 1_000_000_000, "nanosec": stamp % 1_000_000_000}
    others: dict[str, list[float]] = {name: [] for name in PROBABILITY_COLUMNS[1:]}
    return {
        "header": {"stamp": time},
        "cell_id": cell,
        "scene_stamp": time,
        "candidate_index": index,
        "p_success": p,
        **others,
    }


class _Item:
    def __init__(self, message: dict[str, Any], offset: int) -> None:
        self.topic, self.log_time_ns, self.message, self.offset = "/sim/candidate_truth", 0, message, offset


def _link(
    messages: list[dict[str, Any]], scenes: list[SceneKey]
) -> tuple[list[dict[str, Any]], list[q.QuarantineRecord]]:
    rows: list[dict[str, Any]] = []
    records: list[q.QuarantineRecord] = []
    linker = CandidateTruthLinker(
        cell_id="cell-c",
        tolerance_ns=5_000_000,
        accept=lambda message, item: True,
        emit=lambda table, row: rows.append({"table": table, **row}),
        quarantine=records.append,
    )
    for k, message in enumerate(messages):
        linker.add(_Item(message, k))
    linker.link(scenes)
    return rows, records


def test_orphans_duplicates_and_unknown_candidates_are_quarantined() -> None:
    s1, s2 = 10_000_000_000, 20_000_000_000
    scenes = [SceneKey(s1, "scene-1", "2026-03-02", 2), SceneKey(s2, "scene-2", "2026-03-02", 1)]
    rows, records = _link(
        [
            _message(s1 + 1_000_000, index=[0, 1], p=[0.5, 0.25]),  # within the tolerance of scene 1
            _message(s1, index=[0, 1], p=[0.5, 0.25]),  # a second one for scene 1
            _message(30_000_000_000, index=[0], p=[0.5]),  # no such scene
            _message(s2, index=[0, 1], p=[0.5, 0.5]),  # scene 2 logged one candidate
        ],
        scenes,
    )
    assert [(r["table"], r["scene_id"], r["candidate_index"], r["p_success"]) for r in rows] == [
        ("candidate_truth", "scene-1", 0, 0.5),
        ("candidate_truth", "scene-1", 1, 0.25),
    ]
    assert all(r["p_no_pick"] is None for r in rows)  # a code the message does not give reads null
    assert [r.kind for r in records] == [q.DUPLICATE, q.ORPHAN_CANDIDATE_TRUTH, q.ORPHAN_CANDIDATE_TRUTH]
    assert "no such scene" in records[1].reason and "names candidate 1" in records[2].reason


def test_a_malformed_truth_is_refused_in_one_line() -> None:
    with pytest.raises(DecodeError, match=r"CandidateTruth.p_success holds 1 values for 2 candidates"):
        truth_rows(_message(1, index=[0, 1], p=[0.5]))
    with pytest.raises(DecodeError, match=r"outside \[0, 1\]"):
        truth_rows(_message(1, index=[0], p=[1.5]))


@pytest.mark.parametrize("column", [c for c in CANDIDATE_TRUTH.names if c.startswith("p_")])
def test_no_truth_column_enters_a_model(column: str) -> None:
    with pytest.raises(ModelError, match=r"reveal the pick's outcome"):
        check_inputs("features", [column])
