"""Logs in every format the cell writes -> ingest -> the lake holds exactly what was logged."""

from __future__ import annotations

import subprocess
import sys
from collections import Counter
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from pickeval.engine import ray_available
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.manifest import Manifest
from pickeval.logs.reader import find_logs
from pickeval.schemas.lake import TABLES, pick_key, scene_key
from pickeval.schemas.typestore import ros2_typestore
from tests.support.cell_logs import CANDIDATES_PER_SCENE, START_NS, any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

FORMATS = ("ros2-mcap", "ros2-sqlite3", "ros1")


def _bag(root: Path, fmt: str, name: str = "log") -> Path:
    return root / (f"{name}.bag" if fmt == "ros1" else name)


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_round_trips(tmp_path: Path, fmt: str) -> None:
    logs = tmp_path / "logs" / "cell-a"
    written = write_cell_log(_bag(logs, fmt), fmt=fmt, scenes=8, cell_id="cell-a")
    report = ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(topic_map=any_size_map()))
    assert [(r.status, r.reader) for r in report.results] == [("ok", fmt)]
    lake = tmp_path / "lake"

    scenes = Lake(lake).table("scenes")
    assert sorted(scenes["scene_id"].to_pylist()) == sorted(
        scene_key("cell-a", s) for s in written.scene_stamps
    )
    assert scenes["candidate_count"].to_pylist() == [CANDIDATES_PER_SCENE] * 8
    assert Lake(lake).table("candidates").num_rows == written.candidates
    assert Lake(lake).table("segments").num_rows == written.segments
    picks = Lake(lake).table("picks").to_pylist()
    assert {p["attempt_id"]: p["outcome"] for p in picks} == written.picks
    for pick in picks:
        assert pick["pick_id"] == pick_key("cell-a", pick["attempt_id"])
        assert pick["scene_id"] == scene_key("cell-a", written.pick_scene[pick["attempt_id"]])
        assert pick["label"] == (pick["outcome"] == 0)
        assert pick["candidate_index"] == (pick["attempt_id"] - 100) % CANDIDATES_PER_SCENE
    truth = Lake(lake).table("sim_truth")
    assert sorted(truth["pick_id"].to_pylist()) == sorted(p["pick_id"] for p in picks)
    assert Lake(lake).table("quarantine").num_rows == 0

    stamp = written.scene_stamps[5]
    loaded = Lake(lake).scene_images().load([scene_key("cell-a", stamp)])[scene_key("cell-a", stamp)]
    for role, array in written.images[stamp].items():
        assert np.array_equal(getattr(loaded, "rgb" if role == "color" else role), array)


@pytest.mark.parametrize(
    "engine",
    [
        pytest.param("local", id="process-pool"),
        pytest.param(
            "ray",
            marks=[
                pytest.mark.slow,
                pytest.mark.skipif(
                    not ray_available(), reason="Ray is not installed (pip install 'pickeval[ray]')"
                ),
            ],
        ),
    ],
)
def test_parallel_engines_build_the_same_lake_as_one_worker(tmp_path: Path, engine: str) -> None:
    for i, fmt in enumerate(FORMATS):
        write_cell_log(_bag(tmp_path / "logs" / f"cell-{i}", fmt), fmt=fmt, scenes=4, cell_id=f"cell-{i}")
    write_cell_log(
        tmp_path / "logs" / "cell-0" / "later", scenes=4, cell_id="cell-0", start_ns=START_NS + 10**12
    )

    def lake_of(name: str, **options: Any) -> dict[str, list[Any]]:
        """Every row of every table, and the manifest in commit order (less its clock)."""
        ingest(
            [tmp_path / "logs"], tmp_path / name, options=IngestOptions(topic_map=any_size_map(), **options)
        )
        out: dict[str, list[Any]] = {}
        for table in TABLES:
            rows = Lake(tmp_path / name).table(table).to_pylist()
            out[table] = sorted(tuple(sorted(r.items())) for r in rows)
        entries = Manifest.load(tmp_path / name).entries
        out["manifest"] = [(e.source_id, e.path, e.status, e.counts) for e in entries]
        return out

    serial = lake_of("serial", workers=1)
    assert len(serial["scenes"]) == 16
    assert lake_of("parallel", workers=2, engine=engine) == serial


# --- the synthetic cell -----------------------------------------------------------------------------
def _bare(paths: list[Path]) -> dict[str, Any]:
    """What one cell's log holds, read with rosbags alone: capture stamps, candidates, attempts, outcomes."""
    stamps: set[int] = set()
    cells: set[str] = set()
    candidates, attempts, outcomes = 0, {}, {}
    with AnyReader(paths, default_typestore=ros2_typestore()) as reader:
        topics = ("/camera/color/image_raw", "/picking/candidates", "/picking/attempt", "/picking/outcome")
        wanted = [c for c in reader.connections if c.topic in topics]
        for connection, _, raw in reader.messages(connections=wanted):
            # rosbags builds its message classes at run time: their fields are not known statically.
            msg: Any = reader.deserialize(raw, connection.msgtype)
            if connection.topic == "/camera/color/image_raw":
                stamps.add(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
            elif connection.topic == "/picking/candidates":
                candidates += len(msg.candidates)
                cells.add(msg.cell_id)
            elif connection.topic == "/picking/attempt":
                attempts[(msg.cell_id, msg.attempt_id)] = (
                    msg.scene_stamp.sec * 10**9 + msg.scene_stamp.nanosec
                )
            elif connection.topic == "/picking/outcome":
                outcomes[(msg.cell_id, msg.attempt_id)] = msg.code
    (cell,) = cells  # one cell per log
    return {"scenes": {scene_key(cell, s) for s in stamps}, "candidates": candidates, "outcomes": outcomes}


@pytest.mark.slow
@pytest.mark.parametrize("fmt", FORMATS)
def test_the_synthetic_cell_round_trips(tmp_path: Path, fmt: str) -> None:
    out = tmp_path / "sim"
    command = [sys.executable, "-m", "pickeval.cli", "simulate", "--config", "item-cell.toml"]
    command += ["--scenes", "20", "--out", str(out), "--format", fmt, "--cells", "2"]
    subprocess.run(command, check=True, capture_output=True)
    logs = find_logs([out])
    bare = [_bare([log]) for log in logs]
    report = ingest([out], tmp_path / "lake", options=IngestOptions(workers=2))
    assert {r.status for r in report.results} == {"ok"}, [r.message for r in report.results]
    lake = tmp_path / "lake"

    scenes = Lake(lake).table("scenes")
    assert sorted(scenes["scene_id"].to_pylist()) == sorted(set().union(*(b["scenes"] for b in bare)))
    assert Lake(lake).table("candidates").num_rows == sum(b["candidates"] for b in bare)
    outcomes = {k: v for b in bare for k, v in b["outcomes"].items()}
    picks = Lake(lake).table("picks")
    lake_outcomes = {
        (c, a): o
        for c, a, o in zip(
            picks["cell_id"].to_pylist(),
            picks["attempt_id"].to_pylist(),
            picks["outcome"].to_pylist(),
            strict=True,
        )
    }
    assert lake_outcomes == outcomes
    assert Counter(picks["label"].to_pylist())[True] == sum(1 for v in outcomes.values() if v == 0)
    assert Lake(lake).table("sim_truth").num_rows == picks.num_rows
    quarantine = Lake(lake).table("quarantine")
    assert quarantine.num_rows == 0, quarantine.to_pylist()[:3]


def test_a_truncated_log_is_ingested_as_far_as_it_reads_and_the_loss_recorded(tmp_path: Path) -> None:
    bag = tmp_path / "logs" / "cell-a" / "log"
    write_cell_log(bag, scenes=10, cell_id="cell-a", width=200, height=150)
    (storage,) = bag.glob("*.mcap")
    data = storage.read_bytes()
    storage.write_bytes(data[: len(data) * 6 // 10])  # the recorder died mid-write
    report = ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(topic_map=any_size_map()))
    (result,) = report.results
    assert result.status == "partial"
    scenes = Lake(tmp_path / "lake").table("scenes").num_rows
    assert 0 < scenes < 10
    quarantine = Lake(tmp_path / "lake").table("quarantine").to_pylist()
    losses = [
        q for q in quarantine if q["kind"] not in ("missing_outcome", "orphan_attempt", "orphan_outcome")
    ]
    assert losses, quarantine
    assert all(q["source_path"] == str(bag) for q in quarantine)
    entry = Manifest.load(tmp_path / "lake").entries[0]
    assert (entry.status, entry.counts["rows"]["scenes"]) == ("partial", scenes)
