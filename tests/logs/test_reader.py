from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pytest
from rosbags.rosbag2 import Reader as Ros2Reader

from pickeval.logs.msgtypes import normalise_msgtype
from pickeval.logs.reader import LogReadError, find_logs, open_log
from tests.support.logs import (
    ATTEMPT,
    IMAGE,
    JSON_TOPIC,
    PERIOD_NS,
    PROTO_TOPIC,
    START_NS,
    image_bytes,
    storage_file,
    write_json_mcap,
    write_ros1_bag,
    write_ros2_bag,
)

if TYPE_CHECKING:
    from pathlib import Path


@pytest.mark.parametrize(
    ("storage", "zstd", "fmt", "compression"),
    [
        ("mcap", True, "ros2-mcap", "zstd"),
        ("mcap", False, "ros2-mcap", None),
        ("sqlite3", False, "ros2-sqlite3", None),
    ],
)
def test_ros2_bag_reads_typed_messages_in_time_order(
    tmp_path: Path, storage: str, zstd: bool, fmt: str, compression: str | None
) -> None:
    log = write_ros2_bag(tmp_path / "bag", storage=storage, zstd=zstd)
    with open_log(log.path) as src:
        assert src.format == fmt
        assert src.compression == compression
        assert {t: i.msgtype for t, i in src.topics.items()} == log.types
        assert {t: i.expected_count for t, i in src.topics.items()} == log.counts
        messages = list(src.messages())
        assert src.read_counts() == log.counts
        assert src.losses == []
        assert src.start_ns == START_NS
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    attempts = [m.message for m in messages if m.topic == ATTEMPT]
    assert [a.attempt_id for a in attempts] == log.payloads[ATTEMPT]
    assert attempts[2].candidate.cup_mask == 0b101
    assert attempts[0].cup_x.tolist() == pytest.approx([0.0, 0.02])
    images = [m.message for m in messages if m.topic == IMAGE]
    assert images[1].data.tobytes() == image_bytes(1, 32, 24)
    assert all(m.msgtype == log.types[m.topic] for m in messages)


def test_ros1_bag_types_are_normalised_and_decoded(tmp_path: Path) -> None:
    log = write_ros1_bag(tmp_path / "cell.bag", compression="bz2")
    with open_log(log.path) as src:
        assert src.format == "ros1"
        assert src.compression == "bz2"
        assert {t: i.msgtype for t, i in src.topics.items()} == log.types
        attempts = [m for m in src.messages([ATTEMPT])]
        assert src.losses == []
    assert [m.message.attempt_id for m in attempts] == log.payloads[ATTEMPT]
    assert [m.log_time_ns for m in attempts] == log.times[ATTEMPT]
    assert attempts[0].message.header.frame_id == "camera"


def test_topic_and_time_filters(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", attempts=10, images=0)
    start, end = START_NS + 2 * PERIOD_NS, START_NS + 5 * PERIOD_NS
    with open_log(log.path) as src:
        window = list(src.messages([ATTEMPT], start_ns=start, end_ns=end))
        assert list(src.messages([IMAGE])) == []
        # A filtered read says nothing about completeness: no count mismatch may be recorded.
        assert src.losses == []
    assert [m.message.attempt_id for m in window] == [2, 3, 4]  # start inclusive, end exclusive


def test_json_mcap_decodes_to_dicts_and_keeps_undecodable_bytes(tmp_path: Path) -> None:
    log = write_json_mcap(tmp_path / "plain.mcap")
    with open_log(log.path) as src:
        assert src.format == "mcap"
        assert src.topics[JSON_TOPIC].encoding == "json"
        assert src.topics[JSON_TOPIC].undecoded_reason is None
        assert "protobuf" in (src.topics[PROTO_TOPIC].undecoded_reason or "")
        messages = list(src.messages())
        assert src.read_counts() == log.counts
    assert [m.message for m in messages if m.topic == JSON_TOPIC] == log.payloads[JSON_TOPIC]
    assert [m.message for m in messages if m.topic == PROTO_TOPIC] == log.payloads[PROTO_TOPIC]
    assert all(m.offset is not None for m in messages)


def test_undecodable_payload_is_a_recorded_loss_not_an_abort(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", attempts=4, images=2, garbage_attempts=2)
    with open_log(log.path) as src:
        messages = list(src.messages())
        undecodable = [loss for loss in src.losses if loss.kind == "undecodable"]
    assert len(messages) == log.total - 2
    assert len(undecodable) == 2
    assert all(loss.topic == ATTEMPT and loss.messages_lost == 1 for loss in undecodable)


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("mode", ["file", "message"])
def test_rosbag2_file_and_message_compression(tmp_path: Path, storage: str, mode: str) -> None:
    log = write_ros2_bag(tmp_path / "bag", storage=storage, compression_mode=mode)
    with open_log(log.path) as src:
        assert src.compression == f"zstd ({mode})"
        attempts = [m.message.attempt_id for m in src.messages([ATTEMPT])]
        assert src.read_counts() == log.counts
        assert src.losses == []
    assert attempts == log.payloads[ATTEMPT]


def test_metadata_qos_that_matches_nothing_does_not_hide_messages(tmp_path: Path) -> None:
    # rosbags' directory reader matches storage connections on QoS too; a differing profile in
    # metadata.yaml would make it skip every message of the topic.
    log = write_ros2_bag(tmp_path / "bag")
    metadata = log.path / "metadata.yaml"
    text = metadata.read_text()
    profile = "\n".join(
        [
            "offered_qos_profiles:",
            "        - history: keep_last",
            "          depth: 99",
            "          reliability: reliable",
            "          durability: volatile",
            "          deadline: {sec: 0, nsec: 0}",
            "          lifespan: {sec: 0, nsec: 0}",
            "          liveliness: automatic",
            "          liveliness_lease_duration: {sec: 0, nsec: 0}",
            "          avoid_ros_namespace_conventions: false",
        ]
    )
    assert "offered_qos_profiles: []" in text
    metadata.write_text(text.replace("offered_qos_profiles: []", profile))
    with Ros2Reader(log.path) as reference:  # the failure this guards against
        assert sum(1 for _ in reference.messages()) == 0
    with open_log(log.path) as src:
        assert src.read_counts() == log.counts
        assert src.losses == []


def test_metadata_naming_a_missing_file_falls_back_to_the_storage_files(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag")
    metadata = log.path / "metadata.yaml"
    real = storage_file(log.path).name
    metadata.write_text(metadata.read_text().replace(real, "renamed_0.mcap"))
    with open_log(log.path) as src:
        assert sum(1 for _ in src.messages()) == log.total
        reasons = [loss.reason for loss in src.losses if loss.kind == "metadata"]
    assert any("renamed_0.mcap" in r and "missing" in r for r in reasons)
    assert any(real in r and "not listed" in r for r in reasons)


def test_unparsable_metadata_still_reads_the_storage(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", storage="sqlite3")
    (log.path / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with open_log(log.path) as src:
        assert sum(1 for _ in src.messages()) == log.total
        assert [loss.kind for loss in src.losses] == ["metadata"]
        assert src.count_source is not None  # the storage's own counts stand in


def test_metadata_count_disagreeing_with_what_is_read_is_recorded(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", attempts=6)
    metadata = log.path / "metadata.yaml"
    metadata.write_text(metadata.read_text().replace("message_count: 6", "message_count: 9"))
    with open_log(log.path) as src:
        assert src.topics[ATTEMPT].expected_count == 9
        list(src.messages())
        mismatch = [loss for loss in src.losses if loss.kind == "count_mismatch"]
    assert len(mismatch) == 1
    assert mismatch[0].topic == ATTEMPT
    assert mismatch[0].messages_lost == 3


def test_split_bag_without_metadata_reads_all_splits_in_time_order(tmp_path: Path) -> None:
    first = write_ros2_bag(tmp_path / "a", attempts=3, images=0)
    second = write_ros2_bag(tmp_path / "b", attempts=3, images=0, start_ns=START_NS + 10 * PERIOD_NS)
    split = tmp_path / "split"
    split.mkdir()
    shutil.copy(storage_file(second.path), split / "run_1.mcap")
    shutil.copy(storage_file(first.path), split / "run_0.mcap")
    assert find_logs([tmp_path / "split"]) == [split]
    with open_log(split) as src:
        assert src.format == "ros2-mcap"
        assert len(src.storage_files) == 2
        times = [m.log_time_ns for m in src.messages()]
        assert src.read_counts() == {ATTEMPT: 6}
    assert times == sorted(first.times[ATTEMPT] + second.times[ATTEMPT])


def test_find_logs_counts_a_bag_directory_once(tmp_path: Path) -> None:
    bag = write_ros2_bag(tmp_path / "site" / "bag").path
    (tmp_path / "site" / "nested").mkdir()
    ros1 = write_ros1_bag(tmp_path / "site" / "nested" / "old.bag").path
    plain = write_json_mcap(tmp_path / "site" / "plain.mcap").path
    (tmp_path / "site" / "notes.txt").write_text("not a log")
    found = find_logs([tmp_path / "site", bag, storage_file(bag).parent])
    assert sorted(found) == sorted([bag, ros1, plain])


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"", "empty file"),
        (b"hello, this is text\n", "not a ROS bag, MCAP or sqlite3"),
        (b"\x89MC", "truncated"),
    ],
)
def test_unreadable_files_raise_one_line_naming_the_file(tmp_path: Path, content: bytes, reason: str) -> None:
    path = tmp_path / "broken.mcap"
    path.write_bytes(content)
    with pytest.raises(LogReadError) as info:
        open_log(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ")
    assert reason in message
    assert "\n" not in message


def test_missing_path_raises_log_read_error(tmp_path: Path) -> None:
    with pytest.raises(LogReadError, match="no such file"):
        open_log(tmp_path / "absent.bag")


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("sensor_msgs/Image", "sensor_msgs/msg/Image"),
        ("sensor_msgs/msg/Image", "sensor_msgs/msg/Image"),
        ("/tf2_msgs//TFMessage", "tf2_msgs/msg/TFMessage"),
        ("sensor_msgs::msg::dds_::Image_", "sensor_msgs/msg/Image"),
        ("test_msgs/srv/BasicTypes_Event", "test_msgs/srv/BasicTypes_Event"),
    ],
)
def test_normalise_msgtype(name: str, expected: str) -> None:
    assert normalise_msgtype(name) == expected
