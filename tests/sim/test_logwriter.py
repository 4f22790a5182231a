"""Logs the cell writes open with rosbags' AnyReader and the mcap reader, with the contract's topics."""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from ruamel.yaml import YAML

from pickeval.schemas.typestore import ros1_typestore, ros2_typestore
from pickeval.sim.cell import PickCell
from pickeval.sim.config import CellConfig
from pickeval.sim.logwriter import LogWriterError, write_cell_log
from pickeval.sim.messages import CANDIDATE_TRUTH_TOPIC, TOPIC_TYPES

if TYPE_CHECKING:
    from pathlib import Path

SCENES = 4
CONFIG = replace(CellConfig(cell_id="cell-t"), seed=5, candidate_truth=True)  # every topic of the contract


def _write(
    out: Path, fmt: str, *, scenes: int = SCENES, split_size_mb: float = 512.0, seed: int = 5
) -> list[Path]:
    cfg = replace(CONFIG, seed=seed)
    return write_cell_log(
        PickCell(cfg).run(scenes), out, config=cfg, fmt=fmt, split_size_mb=split_size_mb
    ).paths


def test_a_cell_without_candidate_truth_writes_no_such_topic(tmp_path: Path) -> None:
    cfg = replace(CONFIG, candidate_truth=False)
    paths = write_cell_log(PickCell(cfg, render_colour=False).run(2), tmp_path, config=cfg).paths
    with AnyReader(paths, default_typestore=ros2_typestore()) as reader:
        topics = {c.topic for c in reader.connections}
    assert topics == set(TOPIC_TYPES) - {CANDIDATE_TRUTH_TOPIC}


def _read_all(paths: list[Path], fmt: str) -> list[tuple[str, int, bytes]]:
    store = ros1_typestore() if fmt == "ros1" else ros2_typestore()
    with AnyReader(paths, default_typestore=store) as reader:
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]


@pytest.mark.parametrize("fmt", ["ros2-mcap", "ros2-sqlite3", "ros1"])
def test_topics_counts_and_images(tmp_path: Path, fmt: str) -> None:
    paths = _write(tmp_path, fmt)
    store = ros1_typestore() if fmt == "ros1" else ros2_typestore()
    with AnyReader(paths, default_typestore=store) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        assert topics == TOPIC_TYPES
        counts: dict[str, int] = {}
        images: dict[str, Any] = {}  # rosbags' messages: classes built at run time
        for conn, _, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.msgtype == "sensor_msgs/msg/Image" and conn.topic not in images:
                images[conn.topic] = reader.deserialize(raw, conn.msgtype)
    per_scene = [t for t in TOPIC_TYPES if t not in ("/diagnostics", "/tf_static")]
    assert all(counts[t] == SCENES for t in per_scene), counts
    assert counts["/tf_static"] == 1 and counts["/diagnostics"] == 1
    color = images["/camera/color/image_raw"]
    assert (color.encoding, color.height, color.width, color.step) == ("rgb8", 512, 612, 612 * 3)
    depth = images["/camera/depth/image_raw"]
    assert (depth.encoding, depth.step) == ("16UC1", 612 * 2)
    mm = np.frombuffer(depth.data, dtype=np.uint16).reshape(512, 612)
    assert 900 < np.median(mm[mm > 0]) < 1250
    instances = images["/perception/instances"]
    assert instances.encoding == "16UC1" and np.frombuffer(instances.data, np.uint16).max() > 0


def test_mcap_opens_with_the_mcap_reader_with_zstd_chunks(tmp_path: Path) -> None:
    (bag,) = _write(tmp_path, "ros2-mcap")
    (storage,) = bag.glob("*.mcap")
    with storage.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert {ch.topic for ch in summary.channels.values()} == set(TOPIC_TYPES)
        assert {c.compression for c in summary.chunk_indexes} == {"zstd"}
        total = sum(1 for _ in reader.iter_messages())
    assert total == summary.statistics.message_count == 12 * SCENES + 2  # 12 topics a scene with a pick


def test_contract_messages_link_scene_attempt_outcome(tmp_path: Path) -> None:
    paths = _write(tmp_path, "ros2-mcap")
    with AnyReader(paths, default_typestore=ros2_typestore()) as reader:
        msgs: dict[str, list[Any]] = {}  # rosbags' messages: classes built at run time
        for conn, _, raw in reader.messages():
            if conn.topic.startswith(("/picking", "/perception/segments", "/camera/color/image")):
                msgs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    capture = [(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs["/camera/color/image_raw"]]
    assert [(m.header.stamp.sec, m.header.stamp.nanosec) for m in msgs["/perception/segments"]] == capture
    for attempt, outcome, cands in zip(
        msgs["/picking/attempt"], msgs["/picking/outcome"], msgs["/picking/candidates"], strict=True
    ):
        assert (attempt.scene_stamp.sec, attempt.scene_stamp.nanosec) in capture
        assert outcome.attempt_id == attempt.attempt_id
        assert attempt.candidate.candidate_index < len(cands.candidates)
        assert len(attempt.cup_x) == len(CONFIG.gripper.cups)
        assert outcome.code_name in (
            "success",
            "no_pick",
            "drop_in_tote",
            "amnesty",
            "multipick",
            "mispick",
            "damage",
        )


def test_same_seed_same_messages(tmp_path: Path) -> None:
    a = _read_all(_write(tmp_path / "a", "ros2-mcap", scenes=2), "ros2-mcap")
    b = _read_all(_write(tmp_path / "b", "ros2-mcap", scenes=2), "ros2-mcap")
    c = _read_all(_write(tmp_path / "c", "ros2-mcap", scenes=2, seed=6), "ros2-mcap")
    assert a == b
    assert a != c


@pytest.mark.parametrize("fmt", ["ros2-mcap", "ros2-sqlite3", "ros1"])
def test_logs_split_between_scenes_like_the_ros_recorders(tmp_path: Path, fmt: str) -> None:
    paths = _write(tmp_path, fmt, scenes=5, split_size_mb=3.0)
    if fmt == "ros1":
        assert len(paths) >= 2
        assert [p.name.rsplit("_", 1)[1] for p in paths] == [f"{k}.bag" for k in range(len(paths))]
        pieces = [[p] for p in paths]
    else:
        (bag,) = paths  # one bag directory, several storage files, one metadata.yaml
        storage = sorted(p for p in bag.iterdir() if p.name != "metadata.yaml")
        assert len(storage) >= 2 and all(p.name.startswith(bag.name + "_") for p in storage)
        assert not [p for p in bag.iterdir() if p.name.startswith(".")]
        pieces = [[bag]]
    store = ros1_typestore() if fmt == "ros1" else ros2_typestore()
    total: dict[str, int] = {}
    for piece in pieces:
        with AnyReader(piece, default_typestore=store) as reader:
            counts = {c.topic: 0 for c in reader.connections}
            for conn, _, _ in reader.messages():
                counts[conn.topic] += 1
        # Every split holds whole scenes: as many attempts and outcomes as colour images.
        assert counts["/picking/attempt"] == counts["/picking/outcome"] == counts["/camera/color/image_raw"]
        for topic, n in counts.items():
            total[topic] = total.get(topic, 0) + n
    assert total["/camera/color/image_raw"] == 5


def test_merged_metadata_counts_every_split(tmp_path: Path) -> None:
    (bag,) = _write(tmp_path, "ros2-mcap", scenes=5, split_size_mb=3.0)
    info = YAML(typ="safe").load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    storage = sorted(p.name for p in bag.glob("*.mcap"))
    assert info["relative_file_paths"] == storage == [f["path"] for f in info["files"]]
    assert info["message_count"] == sum(f["message_count"] for f in info["files"])
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts["/camera/color/image_raw"] == 5
    assert counts["/tf_static"] == len(storage)  # latched: repeated at the start of every split


def test_bad_format_and_existing_bag_are_refused(tmp_path: Path) -> None:
    with pytest.raises(LogWriterError, match="unknown log format 'ros3'"):
        write_cell_log(PickCell(CONFIG).run(1), tmp_path, config=CONFIG, fmt="ros3")
    _write(tmp_path, "ros1", scenes=1)
    with pytest.raises(LogWriterError, match="exists already"):
        _write(tmp_path, "ros1", scenes=1)
