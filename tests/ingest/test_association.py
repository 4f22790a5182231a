from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest

from pickeval.ingest.association import SceneAssembler
from pickeval.ingest.topic_map import default_topic_map
from pickeval.schemas.images import decode_image
from pickeval.schemas.lake import pick_key, scene_key
from tests.support.cell_logs import _Messages

if TYPE_CHECKING:
    from pickeval.ingest import quarantine as q

M = _Messages(2)
TOPICS = {b.role: b.topic for b in default_topic_map().bindings}
T0 = 1_767_268_800_000_000_000
MS = 1_000_000
W, H = 8, 6


@dataclass(frozen=True)
class Item:
    topic: str
    log_time_ns: int
    message: Any
    offset: int | None = None


class Run:
    """An assembler over the default map (any image size) collecting its rows."""

    def __init__(self, **map_changes: Any) -> None:
        tmap = replace(default_topic_map(), image_width=None, image_height=None, **map_changes)
        self.rows: dict[str, list[dict[str, Any]]] = {}
        self.assembler = SceneAssembler(tmap, cell_id="cell-x", source_id="s1", sink=self._sink)
        self.offset = 0

    def _sink(self, table: str, row: dict[str, Any]) -> None:
        self.rows.setdefault(table, []).append(row)

    def add(self, role: str, message: Any, log_ns: int) -> None:
        self.offset += 100
        self.assembler.add(role, Item(TOPICS[role], log_ns, message, self.offset))

    def images(
        self, stamp: int, *, color_at: int = 0, depth_at: int = 0, size: tuple[int, int] = (W, H)
    ) -> None:
        rgb = np.full((size[1], size[0], 3), 7, np.uint8)
        self.add("color", M.image(stamp + color_at, rgb, "rgb8"), stamp + 10 * MS)
        self.add(
            "depth",
            M.image(stamp + depth_at, np.full((size[1], size[0]), 800, np.uint16), "16UC1"),
            stamp + 12 * MS,
        )
        self.add("camera_info", M.camera_info(stamp, W, H), stamp + 13 * MS)

    def attempt(self, attempt_id: int, scene_stamp: int, log_ns: int) -> None:
        msg = M.t["pickeval_msgs/msg/PickAttempt"](
            header=M.header(log_ns), cell_id="cell-x", attempt_id=attempt_id, scene_stamp=M.time(scene_stamp),
            policy="standard", candidate=M.candidate(0, 0), cup_x=np.zeros(2, np.float32),
            cup_y=np.zeros(2, np.float32), cup_radius=0.01, tote_id="",
            propensity=1.0, policy_epsilon=float("nan"), policy_temperature=float("nan"),
        )  # fmt: skip
        self.add("attempt", msg, log_ns)

    def outcome(self, attempt_id: int, code: int, log_ns: int, name: str | None = None) -> None:
        names = ("success", "no_pick", "drop_in_tote", "amnesty", "multipick", "mispick", "damage")
        msg = M.t["pickeval_msgs/msg/PickOutcome"](
            header=M.header(log_ns), cell_id="cell-x", attempt_id=attempt_id, code=code,
            code_name=name or names[code], lifted_instance_ids=np.array([3], np.uint32), duration=0.5,
        )  # fmt: skip
        self.add("outcome", msg, log_ns)

    def finish(self) -> list[q.QuarantineRecord]:
        return self.assembler.finish().quarantined


def kinds(records: list[q.QuarantineRecord]) -> list[str]:
    return sorted(r.kind for r in records)


def test_images_within_the_tolerance_form_one_scene_stamped_by_the_colour_image() -> None:
    run = Run()
    run.images(T0, depth_at=3 * MS)  # depth stamped 3 ms later: same capture at 5 ms tolerance
    run.images(T0 + 1000 * MS)
    assert run.finish() == []
    scenes = run.rows["scenes"]
    assert [s["stamp_ns"] for s in scenes] == [T0, T0 + 1000 * MS]
    assert scenes[0]["scene_id"] == scene_key("cell-x", T0)
    assert scenes[0]["has_rgb"] and scenes[0]["has_depth"] and not scenes[0]["has_instances"]
    assert (scenes[0]["fx"], scenes[0]["width"]) == (500.0, W)
    image_row = run.rows["scene_images"][0]
    assert np.array_equal(decode_image(image_row["depth"]), np.full((H, W), 800, np.uint16))
    assert image_row["instances"] is None


def test_stamps_beyond_the_tolerance_are_separate_scenes() -> None:
    run = Run()
    run.images(T0, depth_at=8 * MS)
    records = run.finish()
    assert [s["has_rgb"] for s in run.rows["scenes"]] == [True, False]
    assert records == []


def test_a_wider_tolerance_from_the_map_joins_them() -> None:
    run = Run(association_tolerance_ns=10 * MS)
    run.images(T0, depth_at=8 * MS)
    run.finish()
    assert len(run.rows["scenes"]) == 1


def test_attempt_links_to_its_scene_and_outcome_to_its_attempt() -> None:
    run = Run()
    run.images(T0)
    run.attempt(7, T0 + 2 * MS, T0 + 500 * MS)  # scene_stamp within the tolerance
    run.outcome(7, 4, T0 + 1500 * MS)
    assert run.finish() == []
    (pick,) = run.rows["picks"]
    assert pick["pick_id"] == pick_key("cell-x", 7)
    assert pick["scene_id"] == scene_key("cell-x", T0)
    assert (pick["outcome"], pick["outcome_code"], pick["label"]) == (4, "multipick", False)
    assert pick["attempt_stamp"] == T0 + 500 * MS and pick["outcome_stamp"] == T0 + 1500 * MS
    assert pick["lifted_instance_ids"] == [3]


def test_orphans_and_missing_outcomes_are_quarantined_not_dropped() -> None:
    run = Run()
    run.images(T0)
    run.attempt(1, T0 + 900 * MS, T0 + 950 * MS)  # no scene at that stamp
    run.outcome(1, 0, T0 + 1000 * MS)  # outcome of the orphan attempt
    run.attempt(2, T0, T0 + 1100 * MS)  # never gets an outcome
    run.outcome(99, 0, T0 + 1200 * MS)  # no such attempt
    records = run.finish()
    assert kinds(records) == ["missing_outcome", "orphan_attempt", "orphan_outcome", "orphan_outcome"]
    assert "picks" not in run.rows
    orphan = next(r for r in records if r.kind == "orphan_attempt")
    assert orphan.topic == TOPICS["attempt"] and orphan.offset is not None
    assert str(T0 + 900 * MS) in orphan.reason


def test_duplicates_keep_the_first_message_and_quarantine_the_second() -> None:
    run = Run()
    run.images(T0)
    run.add("color", M.image(T0, np.zeros((H, W, 3), np.uint8), "rgb8"), T0 + 20 * MS)
    run.attempt(1, T0, T0 + 500 * MS)
    run.attempt(1, T0, T0 + 501 * MS)
    run.outcome(1, 0, T0 + 900 * MS)
    run.outcome(1, 1, T0 + 901 * MS)
    records = run.finish()
    assert kinds(records) == ["duplicate", "duplicate", "duplicate"]
    assert len(run.rows["picks"]) == 1 and run.rows["picks"][0]["outcome_code"] == "success"
    kept = decode_image(run.rows["scene_images"][0]["rgb"])
    assert kept[0, 0, 0] == 7  # the first colour image, not the zeros of the second


def test_an_image_of_another_size_is_quarantined_and_the_scene_kept() -> None:
    run = Run()
    run.images(T0)
    run.add("instances", M.image(T0, np.ones((H // 2, W // 2), np.uint16), "16UC1"), T0 + 30 * MS)
    records = run.finish()
    assert kinds(records) == ["bad_image"]
    assert "instances image is 4x3, the scene's images are 8x6" in records[0].reason
    (scene,) = run.rows["scenes"]
    assert scene["has_rgb"] and not scene["has_instances"]


def test_an_image_of_the_wrong_encoding_is_quarantined() -> None:
    run = Run()
    run.add("depth", M.image(T0, np.zeros((H, W), np.float32), "32FC1"), T0 + 10 * MS)
    records = run.finish()
    assert kinds(records) == ["bad_image"]
    assert "expects '16UC1'" in records[0].reason


def test_captures_are_written_while_the_log_goes_by_and_late_messages_quarantined() -> None:
    run = Run()
    run.images(T0)
    run.images(T0 + 6000 * MS)  # 6 s later: the first capture is complete and written
    assert len(run.rows["scenes"]) == 1
    run.add("instances", M.image(T0, np.ones((H, W), np.uint16), "16UC1"), T0 + 6100 * MS)
    records = run.finish()
    assert kinds(records) == ["late_message"]
    assert len(run.rows["scenes"]) == 2


def test_a_message_of_another_cell_is_quarantined() -> None:
    run = Run()
    run.images(T0)
    msg = M.t["pickeval_msgs/msg/SegmentArray"](header=M.header(T0), cell_id="cell-other", segments=[])
    run.add("segments", msg, T0 + 20 * MS)
    assert kinds(run.finish()) == ["cell_mismatch"]


@pytest.mark.parametrize(("code", "name"), [(9, "success"), (0, "no_pick")])
def test_an_unknown_or_inconsistent_outcome_code_is_quarantined(code: int, name: str) -> None:
    run = Run()
    run.images(T0)
    run.attempt(1, T0, T0 + 500 * MS)
    run.outcome(1, code, T0 + 900 * MS, name=name)
    assert kinds(run.finish()) == ["bad_outcome", "missing_outcome"]
    assert "picks" not in run.rows
