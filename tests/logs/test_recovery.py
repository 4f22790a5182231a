"""Damaged logs: truncated copies are recovered up to their last complete chunk or record."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pytest

from pickeval.logs.reader import LogReadError, open_log
from tests.support.logs import ATTEMPT, IMAGE, storage_file, truncated_copy, write_ros1_bag, write_ros2_bag

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.logs.raw import ReadLoss

# 320x240 RGB frames are ~230 kB: 12 of them span three 1 MiB MCAP chunks and many small ROS 1 chunks.
BIG: dict[str, Any] = {"images": 12, "width": 320, "height": 240}


def _read(path: Path) -> tuple[int, list[ReadLoss]]:
    with open_log(path) as src:
        count = sum(1 for _ in src.messages())
        return count, list(src.losses)


def test_truncated_mcap_recovers_the_complete_chunks(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", zstd=True, **BIG)
    full = storage_file(log.path)
    cut = truncated_copy(full, tmp_path / "cut.mcap", 0.6)
    count, losses = _read(cut)
    assert 0 < count < log.total
    truncated = [loss for loss in losses if loss.kind == "truncated"]
    assert len(truncated) == 1
    assert truncated[0].offset is not None
    assert 0 < truncated[0].offset < cut.stat().st_size


def test_truncated_mcap_in_a_bag_directory_records_the_count_shortfall(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", **BIG)
    file = storage_file(log.path)
    data = file.read_bytes()
    file.write_bytes(data[: len(data) // 2])
    with open_log(log.path) as src:
        read = sum(1 for _ in src.messages())
        kinds = {loss.kind for loss in src.losses}
        lost = sum(loss.messages_lost or 0 for loss in src.losses if loss.kind == "count_mismatch")
    assert 0 < read < log.total
    assert {"truncated", "count_mismatch"} <= kinds
    assert lost == log.total - read  # metadata.yaml's counts say exactly what is missing


def test_uncompressed_mcap_cut_inside_its_only_chunk_keeps_the_complete_records(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", attempts=20, images=0)
    cut = truncated_copy(storage_file(log.path), tmp_path / "cut.mcap", 0.45)
    count, losses = _read(cut)
    assert 0 < count < log.total
    assert "messages of the cut chunk" in next(loss.reason for loss in losses if loss.kind == "truncated")


def test_mcap_cut_in_its_summary_lost_no_messages(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag", zstd=True)
    full = storage_file(log.path)
    cut = truncated_copy(full, tmp_path / "cut.mcap", 1 - 20 / full.stat().st_size)  # footer gone
    count, losses = _read(cut)
    assert count == log.total
    (loss,) = [loss for loss in losses if loss.kind == "truncated"]
    assert loss.messages_lost == 0


@pytest.mark.parametrize("compression", [None, "lz4"])
def test_truncated_ros1_bag_recovers_the_complete_chunks(tmp_path: Path, compression: str | None) -> None:
    log = write_ros1_bag(tmp_path / "cell.bag", chunk_threshold=200_000, compression=compression, **BIG)
    cut = truncated_copy(log.path, tmp_path / "cut.bag", 0.5)
    with open_log(cut) as src:
        messages = list(src.messages())
        losses = list(src.losses)
    assert 0 < len(messages) < log.total
    (loss,) = [loss for loss in losses if loss.kind == "truncated"]
    assert loss.offset is not None and 0 < loss.offset < cut.stat().st_size
    # Recovered messages are complete and decoded, in time order.
    times = [m.log_time_ns for m in messages]
    assert times == sorted(times)
    ids = [m.message.attempt_id for m in messages if m.topic == ATTEMPT]
    assert ids == list(range(len(ids)))
    assert all(m.message.width == 320 for m in messages if m.topic == IMAGE)


def test_ros1_bag_cut_in_its_index_lost_no_messages(tmp_path: Path) -> None:
    log = write_ros1_bag(tmp_path / "cell.bag", chunk_threshold=200_000, **BIG)
    cut = truncated_copy(log.path, tmp_path / "cut.bag", 0.999)
    count, losses = _read(cut)
    assert count == log.total
    (loss,) = [loss for loss in losses if loss.kind == "truncated"]
    assert loss.messages_lost == 0


def test_file_cut_before_any_message_is_one_clear_error(tmp_path: Path) -> None:
    log = write_ros1_bag(tmp_path / "cell.bag", **BIG)
    cut = truncated_copy(log.path, tmp_path / "cut.bag", 0.001)
    with pytest.raises(LogReadError) as info:
        open_log(cut)
    assert str(info.value).startswith(f"{cut}: ")
    assert "\n" not in str(info.value)
