"""ROS 1 files that are no readable bag (encrypted, another version) are refused with the reason."""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

import pytest

from pickeval.errors import LogReadError
from pickeval.logs import open_log
from pickeval.logs.formats import MAGIC_ROS1

if TYPE_CHECKING:
    from pathlib import Path


def _record(fields: dict[str, bytes], data: bytes) -> bytes:
    header = b"".join(
        struct.pack("<I", len(k) + 1 + len(v)) + k.encode() + b"=" + v for k, v in fields.items()
    )
    return struct.pack("<I", len(header)) + header + struct.pack("<I", len(data)) + data


def test_an_encrypted_bag_is_refused_with_its_encryptor(tmp_path: Path) -> None:
    bag = tmp_path / "secret.bag"
    fields = {"op": b"\x03", "encryptor": b"rosbag/AesCbcEncryptor", "index_pos": struct.pack("<Q", 0)}
    bag.write_bytes(MAGIC_ROS1 + _record(fields, b" " * 4000))
    with pytest.raises(LogReadError, match=r"encrypted \(rosbag/AesCbcEncryptor\); decrypt it"):
        open_log(bag)


def test_a_bag_of_another_version_is_refused(tmp_path: Path) -> None:
    bag = tmp_path / "old.bag"
    bag.write_bytes(b"#ROSBAG V1.2\n" + b"\x00" * 64)
    with pytest.raises(LogReadError, match=r"old\.bag"):
        open_log(bag)
