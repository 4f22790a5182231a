"""``PickAttempt.tote_id`` reaches ``picks.tote_id``; logs of recorders without the field ingest as before,
with a null tote id, in every format (ROS 1, rosbag2 MCAP and sqlite3, a lone MCAP file, a rosbag2
without embedded definitions)."""

from __future__ import annotations

import shutil
import sqlite3
from contextlib import closing
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import pytest
from rosbags.rosbag1 import Reader as Ros1Reader

from pickeval.ingest import IngestOptions, ingest
from pickeval.ingest.picks import attempt_values
from pickeval.lake import Lake
from pickeval.sim.cell import PickCell
from pickeval.sim.config import CellConfig, ToteConfig
from pickeval.sim.logwriter import write_cell_log as write_sim_log
from tests.support.cell_logs import any_size_map, write_cell_log
from tests.support.logs import make_attempt

if TYPE_CHECKING:
    from pathlib import Path

# How the log is written and handed to ingest: "mcap-file" is the storage file of a rosbag2 MCAP taken
# out of its bag directory (pickeval's own MCAP reader); "sqlite3-bare" a rosbag2 sqlite3 whose
# definitions were removed, as rosbag2 before Iron records none (pickeval's definitions decode it).
PATHS = ("ros1", "ros2-sqlite3", "ros2-mcap", "mcap-file", "sqlite3-bare")


def _ingest(
    tmp_path: Path, path: str, *, tote_ids: bool
) -> tuple[list[dict[str, Any]], dict[int, str | None]]:
    fmt = {"mcap-file": "ros2-mcap", "sqlite3-bare": "ros2-sqlite3"}.get(path, path)
    logs = tmp_path / f"logs-{tote_ids}"
    bag = logs / "cell-a" / ("log.bag" if fmt == "ros1" else "log")
    written = write_cell_log(bag, fmt=fmt, scenes=6, cell_id="cell-a", tote_ids=tote_ids)
    if path == "mcap-file":
        (storage,) = bag.glob("*.mcap")
        shutil.move(storage, logs / "cell-a" / "log.mcap")
        shutil.rmtree(bag)
    if path == "sqlite3-bare":
        (storage,) = bag.glob("*.db3")
        with closing(sqlite3.connect(storage)) as db, db:
            db.execute("DELETE FROM message_definitions")
    lake = tmp_path / f"lake-{tote_ids}"
    report = ingest([logs], lake, options=IngestOptions(topic_map=any_size_map(), workers=1))
    results = [(r.status, r.reader, r.message) for r in report.results]
    assert [r[:2] for r in results] == [("ok", fmt)], results
    assert Lake(lake).table("quarantine").num_rows == 0
    picks = sorted(Lake(lake).table("picks").to_pylist(), key=lambda p: p["attempt_id"])
    return picks, written.pick_tote


@pytest.mark.parametrize("path", PATHS)
def test_tote_ids_are_ingested_and_older_logs_read_the_same_with_a_null(tmp_path: Path, path: str) -> None:
    new, new_totes = _ingest(tmp_path, path, tote_ids=True)
    old, old_totes = _ingest(tmp_path, path, tote_ids=False)
    assert {p["attempt_id"]: p["tote_id"] for p in new} == new_totes
    assert len(set(new_totes.values())) == 3  # two scenes a tote
    assert all(p["tote_id"] is None for p in old) and set(old_totes.values()) == {None}
    # Apart from the tote id (and the hash of the source's bytes) the older log gives the same rows.
    ignore = {"tote_id", "source_id"}
    assert [{k: v for k, v in p.items() if k not in ignore} for p in old] == [
        {k: v for k, v in p.items() if k not in ignore} for p in new
    ]


def test_a_ros1_log_of_an_older_recorder_carries_the_older_definition(tmp_path: Path) -> None:
    def attempt_connection(tote_ids: bool) -> tuple[str, str]:
        bag = tmp_path / f"{tote_ids}.bag"
        write_cell_log(bag, fmt="ros1", scenes=2, tote_ids=tote_ids)
        with Ros1Reader(bag) as reader:
            (conn,) = [c for c in reader.connections if c.msgtype == "pickeval_msgs/msg/PickAttempt"]
            return conn.digest, conn.msgdef.data

    new_md5, new_text = attempt_connection(True)
    old_md5, old_text = attempt_connection(False)
    assert new_md5 != old_md5  # a ROS 1 reader matching md5sums sees two types: each is read by its own text
    assert "string tote_id" in new_text and "tote_id" not in old_text


def test_an_attempt_without_the_field_or_with_an_empty_one_has_a_null_tote() -> None:
    from pickeval.schemas.typestore import ros2_typestore

    message = make_attempt(ros2_typestore(), 3, 10_000)
    assert attempt_values(message)["tote_id"] == "cell-a-T00001"
    assert attempt_values(replace(message, tote_id=""))["tote_id"] is None  # the cell does not know it
    as_json: dict[str, Any] = {
        "header": {"stamp": {"sec": 0, "nanosec": 10_000}},
        "scene_stamp": {"sec": 0, "nanosec": 9_000},
        "policy": "standard",
        "candidate": {
            "candidate_index": 0,
            "target_instance_id": 1,
            "pixel_u": 1.0,
            "pixel_v": 2.0,
            "point": {"x": 0.0, "y": 0.0, "z": 1.0},
            "approach": {"x": 0.0, "y": 0.0, "z": 1.0},
            "wrist_rotation": 0.0,
            "cup_mask": 1,
            "score": 0.5,
        },
        "cup_x": [0.0],
        "cup_y": [0.0],
        "cup_radius": 0.01,
    }
    assert attempt_values(as_json)["tote_id"] is None  # a JSON channel of an older recorder
    assert attempt_values({**as_json, "tote_id": "T-7"})["tote_id"] == "T-7"


def test_the_synthetic_cells_totes_reach_the_lake(tmp_path: Path) -> None:
    cfg = replace(CellConfig(cell_id="cell-z"), tote=replace(ToteConfig(), scenes_per_tote=3))
    scenes = list(PickCell(cfg, render_colour=False).run(7))
    write_sim_log(iter(scenes), tmp_path / "logs", config=cfg)
    ingest([tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(workers=1))
    picks = Lake(tmp_path / "lake").table("picks", columns=["attempt_id", "tote_id"]).to_pylist()
    expected = {s.attempt_id: s.tote_id for s in scenes if s.executed is not None}
    assert {p["attempt_id"]: p["tote_id"] for p in picks} == expected
    assert sorted(set(expected.values())) == ["cell-z-T00001", "cell-z-T00002", "cell-z-T00003"]
