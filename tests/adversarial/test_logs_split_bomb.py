"""Threat: a file-compressed rosbag2 split (``x.mcap.zstd``) of a few hundred kilobytes that inflates
to far more than any recorder writes, filling the disk of the temporary folder it is inflated into.

Guaranteed: a split is inflated as a stream, never past ``open_log(path, max_split_bytes=...)``
(64 GiB by default) nor into the last gibibyte of free space of the temporary folder. Beyond either
the split is an ``unreadable_file`` loss that names the bound, its partial output is removed, and the
other splits of the bag are read. Here the bound is 8 MiB and the bomb inflates to 256 MiB.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import zstandard

from pickeval.logs import reader as reader_module
from pickeval.logs.reader import DEFAULT_MAX_SPLIT_BYTES, open_log
from tests.support.logs import ATTEMPT, write_ros2_bag

if TYPE_CHECKING:
    import pytest

    from pickeval.logs.source import LogSource

BOUND = 8 << 20
BOMB = 256 << 20


def _bag_with_a_bomb_split(root: Path) -> Path:
    """A file-compressed bag of one good split, and a second split replaced by a zstd bomb."""
    bag = root / "cell"
    write_ros2_bag(bag, compression_mode="file", attempts=4)
    (good,) = sorted(bag.glob("*.mcap.zstd"))
    bomb = good.with_name(good.name.replace(".mcap.zstd", "_1.mcap.zstd"))
    compressor = zstandard.ZstdCompressor(level=1)
    with bomb.open("wb") as out, compressor.stream_writer(out) as writer:
        zeros = bytes(1 << 20)
        for _ in range(BOMB >> 20):
            writer.write(zeros)
    assert bomb.stat().st_size < BOMB // 100
    return bag


def _read(src: LogSource) -> list[int]:
    return [m.message.attempt_id for m in src.messages([ATTEMPT])]


def test_a_split_inflating_beyond_the_bound_is_an_unreadable_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    bag = _bag_with_a_bomb_split(tmp_path)
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    with open_log(bag, max_split_bytes=BOUND) as src:
        ids = _read(src)
        losses = [loss for loss in src.losses if loss.kind == "unreadable_file"]
        left = sorted(p.name for p in scratch.rglob("*.mcap"))
    assert ids == [0, 1, 2, 3]  # the good split is read
    (loss,) = losses
    assert loss.file is not None and loss.file.name.endswith("_1.mcap.zstd")
    assert f"inflates beyond {BOUND} bytes, the bound of {BOUND} bytes (max_split_bytes)" in loss.reason
    assert left == ["cell.mcap"]  # the good split; the bomb's partial output is gone


class _Usage(NamedTuple):
    total: int
    used: int
    free: int


def test_a_split_never_fills_the_disk(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    bag = _bag_with_a_bomb_split(tmp_path)
    reserve = reader_module.DISK_RESERVE_BYTES
    partial: list[int] = []
    real_unlink = Path.unlink

    def unlink(self: Path, missing_ok: bool = False) -> None:
        if self.exists():
            partial.append(self.stat().st_size)
        real_unlink(self, missing_ok=missing_ok)

    monkeypatch.setattr(shutil, "disk_usage", lambda path: _Usage(reserve * 4, 0, reserve + BOUND))
    monkeypatch.setattr(Path, "unlink", unlink)
    with open_log(bag) as src:
        ids = _read(src)
        (loss,) = [loss for loss in src.losses if loss.kind == "unreadable_file"]
    assert ids == [0, 1, 2, 3]
    assert "the free disk space of" in loss.reason
    assert f"less a reserve of {reserve} bytes" in loss.reason
    assert partial and max(partial) <= BOUND  # never wrote into the reserve


def test_the_default_split_bound_is_64_gibibytes() -> None:
    assert DEFAULT_MAX_SPLIT_BYTES == 64 << 30
