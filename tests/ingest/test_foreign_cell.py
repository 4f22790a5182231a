"""A cell that names its topics differently, compresses colour and logs depth in metres."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.ingest.topic_map import load_topic_map
from pickeval.lake import Lake
from pickeval.schemas.lake import scene_key
from tests.support.cell_logs import Topics, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

FOREIGN_TOPICS = Topics(
    color="/rgb/compressed",
    depth="/depth/metres",
    camera_info="/rgb/info",
    instances="/seg/ids",
    segments="/seg/segments",
    candidates="/grasp/candidates",
    attempt="/grasp/attempt",
    outcome="/grasp/result",
)

MAP = """
name = "cell-b"
cell_id = "cell-b"
association_tolerance_ms = 10
[roles.color]
topic = "/rgb/compressed"
encoding = "{color}"
[roles.depth]
topic = "/depth/metres"
encoding = "32FC1"
[roles.instances]
topic = "/seg/ids"
encoding = "32SC1"
[roles.camera_info]
topic = "/rgb/info"
[roles.segments]
topic = "/seg/segments"
[roles.candidates]
topic = "/grasp/candidates"
[roles.attempt]
topic = "/grasp/attempt"
[roles.outcome]
topic = "/grasp/result"
"""


@pytest.mark.parametrize(("color", "fmt"), [("jpeg", "ros2-mcap"), ("png", "ros1")])
def test_a_foreign_cell_is_ingested_through_its_topic_map(tmp_path: Path, color: str, fmt: str) -> None:
    name = "log.bag" if fmt == "ros1" else "log"
    log = write_cell_log(
        tmp_path / "logs" / name, fmt=fmt, scenes=5, cell_id="robot-17", width=80, height=60,
        topics=FOREIGN_TOPICS, color=color, depth="32FC1", instances="32SC1", sim_truth=False,
    )  # fmt: skip
    map_path = tmp_path / "cell-b.toml"
    map_path.write_text(MAP.format(color=color))
    report = ingest(
        [tmp_path / "logs"], tmp_path / "lake", options=IngestOptions(topic_map=load_topic_map(map_path))
    )
    (result,) = report.results
    assert result.status == "ok", result.message
    assert result.cell_id == "cell-b"  # the map's override, not the messages' robot-17
    assert result.counts["topics"]["/tf"] == 5  # a topic outside the contract is counted, not read

    scenes = Lake(tmp_path / "lake").table("scenes")
    assert sorted(scenes["stamp_ns"].to_pylist()) == log.scene_stamps
    assert set(scenes["cell_id"].to_pylist()) == {"cell-b"}
    assert all(scenes["has_rgb"].to_pylist()) and all(scenes["has_depth"].to_pylist())
    picks = Lake(tmp_path / "lake").table("picks")
    assert dict(zip(picks["attempt_id"].to_pylist(), picks["outcome"].to_pylist(), strict=True)) == log.picks
    assert Lake(tmp_path / "lake").table("sim_truth").num_rows == 0
    assert Lake(tmp_path / "lake").table("quarantine").num_rows == 0

    stamp = log.scene_stamps[3]
    images = (
        Lake(tmp_path / "lake").scene_images().load([scene_key("cell-b", stamp)])[scene_key("cell-b", stamp)]
    )
    truth = log.images[stamp]
    assert images.depth is not None and images.depth.dtype == np.uint16
    assert np.array_equal(images.depth, truth["depth"])  # metres back to the logged millimetres
    assert np.array_equal(images.instances, truth["instances"])  # type: ignore[arg-type]
    assert images.rgb is not None and images.rgb.shape == truth["color"].shape
    if color == "png":
        assert np.array_equal(images.rgb, truth["color"])
    else:  # JPEG of noise is far from exact, but channel order and scale must be right
        assert np.corrcoef(images.rgb.reshape(-1, 3)[:, 0], truth["color"].reshape(-1, 3)[:, 0])[0, 1] > 0.5


def test_the_default_map_on_a_foreign_log_says_which_map_to_pass(tmp_path: Path) -> None:
    write_cell_log(tmp_path / "logs" / "log", scenes=2, topics=FOREIGN_TOPICS, sim_truth=False, noise=False)
    (tmp_path / "logs" / "empty.bag").write_bytes(b"")
    result = CliRunner().invoke(app, ["ingest", str(tmp_path / "logs"), "--lake", str(tmp_path / "lake")])
    assert result.exit_code == 1  # nothing at all could be read
    lines = [line for line in result.output.splitlines() if line.startswith("failed")]
    assert len(lines) == 2
    assert any("empty.bag: empty file" in line for line in lines)
    assert any(
        "none of the topics of topic map 'synthetic-cell'" in line for line in " ".join(lines).split("failed")
    )


def test_an_unknown_key_in_the_map_is_a_usage_error(tmp_path: Path) -> None:
    map_path = tmp_path / "bad.toml"
    map_path.write_text("colour = 1\n" + MAP.format(color="jpeg"))
    result = CliRunner().invoke(
        app, ["ingest", str(tmp_path), "--lake", str(tmp_path / "lake"), "--topic-map", str(map_path)]
    )
    assert result.exit_code == 2
    assert "unknown field colour" in result.output
