"""Threat: a YAML alias bomb (a "billion laughs") of 600 bytes in a rosbag2 ``metadata.yaml``: nine
anchored lists, each of nine aliases of the one before, are 9^9 leaves once walked (80 s, 2.8 GB and
a ``MemoryError`` traceback when the metadata's types were checked), and a document nested far deeper
than any metadata.

Guaranteed: a YAML document with an alias, or nested more than 64 deep, is refused at once (no
expansion), in one line that names metadata.yaml, the line and why; the storage files are read
without it, and inspect reads them too. The same reader serves every YAML pickeval reads.
"""

from __future__ import annotations

import tracemalloc
from typing import TYPE_CHECKING

import pytest

from pickeval.config.yaml_text import MAX_YAML_DEPTH, YamlRefusedError, load_yaml
from pickeval.logs.inspect import inspect_log
from pickeval.logs.reader import open_log
from tests.support.logs import write_ros2_bag

if TYPE_CHECKING:
    from pathlib import Path


def _laughs() -> str:
    lines = [
        "rosbag2_bagfile_information:",
        '  a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]',
    ]
    for k in range(1, 9):
        lines.append(f"  a{k}: &a{k} [" + ",".join([f"*a{k - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n  version: 5\n"


def test_the_bomb_is_small() -> None:
    assert len(_laughs()) < 700


@pytest.mark.parametrize(
    ("text", "says"),
    [
        (_laughs(), "line 3 holds the YAML alias *a0"),
        (
            "rosbag2_bagfile_information:\n  x: " + "[" * 5000 + "]" * 5000 + "\n",
            "line 2 nests mappings or lists more than 64 deep",
        ),
    ],
)
def test_an_alias_bomb_in_metadata_is_refused_and_the_storage_read(
    tmp_path: Path, text: str, says: str
) -> None:
    log = write_ros2_bag(tmp_path / "bag")
    (log.path / "metadata.yaml").write_text(text)
    tracemalloc.start()
    try:
        with open_log(log.path) as src:
            assert sum(1 for _ in src.messages()) == log.total
            (loss,) = [loss for loss in src.losses if loss.kind == "metadata"]
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 << 20  # 9^9 leaves were never built
    assert loss.reason.startswith(f"metadata.yaml cannot be parsed: {says}")
    assert loss.reason.endswith("the storage files are read without it") and "\n" not in loss.reason
    assert loss.file == log.path / "metadata.yaml"
    assert inspect_log(log.path).messages_read == log.total


def test_yaml_without_aliases_reads_and_an_anchor_alone_is_harmless() -> None:
    assert load_yaml("a: &x [1, 2]\nb: {c: 3}\n") == {"a": [1, 2], "b": {"c": 3}}
    nested = "a: " + "[" * (MAX_YAML_DEPTH - 1) + "]" * (MAX_YAML_DEPTH - 1)
    assert load_yaml(nested)
    with pytest.raises(YamlRefusedError, match=r"^line 2 holds the YAML alias \*x; .*: write it out$"):
        load_yaml("a: &x 1\nb: *x\n")
