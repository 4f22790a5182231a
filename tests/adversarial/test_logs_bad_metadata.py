"""Threat: a rosbag2 ``metadata.yaml`` with values of the wrong type (``message_count: abc``,
``starting_time: 5``, ``topics_with_message_count`` not a list, a mapping where a string belongs),
bytes that are not UTF-8, or YAML that is a list or a scalar instead of a mapping.

Guaranteed: no traceback, in reading or in inspect. The metadata is set aside with one ``metadata``
ReadLoss whose reason names the key (or says why the file cannot be parsed), and the storage files are
read without it: every message comes through.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import pytest
from ruamel.yaml import YAML

from pickeval.logs.inspect import inspect_log
from pickeval.logs.reader import open_log
from tests.support.logs import write_ros2_bag

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path


def _info(document: Any) -> dict[str, Any]:
    info: dict[str, Any] = document["rosbag2_bagfile_information"]
    return info


def _set(key: str, value: Any) -> Callable[[Any], None]:
    return lambda document: _info(document).__setitem__(key, value)


def _topic_name(document: Any) -> None:
    _info(document)["topics_with_message_count"][0]["topic_metadata"]["name"] = {"a": 1}


EDITS: dict[str, tuple[Callable[[Any], None], str]] = {
    "message_count_text": (_set("message_count", "abc"), "message_count is 'abc', not an integer"),
    "starting_time_int": (_set("starting_time", 5), "starting_time is 5, not a mapping"),
    "topics_not_list": (
        _set("topics_with_message_count", "x"),
        "topics_with_message_count is 'x', not a list",
    ),
    "topics_entry_scalar": (_set("topics_with_message_count", [7]), "topics_with_message_count[0] is 7"),
    "storage_mapping": (_set("storage_identifier", {"a": 1}), "storage_identifier is {'a': 1}, not a string"),
    "topic_name_mapping": (_topic_name, "topics_with_message_count[0].topic_metadata.name is {'a': 1}"),
    "files_mapping": (_set("relative_file_paths", {"a": 1}), "relative_file_paths is {'a': 1}, not a list"),
    "duration_text": (_set("duration", {"nanoseconds": "long"}), "duration.nanoseconds is 'long'"),
}

RAW: dict[str, tuple[bytes, str]] = {
    "not_utf8": (b"rosbag2_bagfile_information:\n  version: \xff\xfe\n", "cannot be parsed"),
    "a_list": (b"- 1\n- 2\n", "has no rosbag2_bagfile_information"),
    "a_scalar": (b"42\n", "has no rosbag2_bagfile_information"),
    "info_is_a_list": (b"rosbag2_bagfile_information: [1, 2]\n", "rosbag2_bagfile_information is [1, 2]"),
}


def _check(bag: Path, total: int, says: str) -> None:
    with open_log(bag) as src:
        assert sum(1 for _ in src.messages()) == total
        (loss,) = [loss for loss in src.losses if loss.kind == "metadata"]
    assert says in loss.reason
    assert loss.reason.endswith("the storage files are read without it")
    assert loss.file == bag / "metadata.yaml"
    report = inspect_log(bag)
    assert report.messages_read == total


@pytest.mark.parametrize("case", sorted(EDITS))
def test_wrong_type_in_metadata_names_the_key_and_reads_the_storage(tmp_path: Path, case: str) -> None:
    log = write_ros2_bag(tmp_path / "bag")
    metadata = log.path / "metadata.yaml"
    yaml = YAML(typ="safe")
    document = yaml.load(metadata.read_text())
    edit, says = EDITS[case]
    edit(document)
    with metadata.open("w") as f:
        yaml.dump(document, f)
    _check(log.path, log.total, says)


@pytest.mark.parametrize("case", sorted(RAW))
def test_metadata_that_is_not_a_mapping_reads_the_storage(tmp_path: Path, case: str) -> None:
    log = write_ros2_bag(tmp_path / "bag")
    text, says = RAW[case]
    (log.path / "metadata.yaml").write_bytes(text)
    _check(log.path, log.total, says)
