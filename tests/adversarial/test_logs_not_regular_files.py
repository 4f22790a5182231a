"""Threat: inputs that are not regular files: a symlink loop in an input folder, a FIFO named
``x.mcap`` (opening it waits for a writer forever), a symlink to ``/dev/zero`` named ``*.mcap`` (reading
it never ends), a broken symlink.

Guaranteed: `search_logs` finds every good log beside them and passes over each of them with one line
of reason (`LogSearch.skipped`); `find_logs` returns the same logs. Nothing is opened before its
``stat`` says it is a regular file, so nothing blocks; `open_log` on such a path is one clear
`LogReadError`. Each call here runs under a 10 s alarm, so a regression fails instead of hanging.
"""

from __future__ import annotations

import os
import signal
from typing import TYPE_CHECKING, Any

import pytest

from pickeval.logs.inspect import inspect_logs
from pickeval.logs.reader import LogReadError, find_logs, open_log, search_logs
from tests.support.logs import write_json_mcap, write_ros2_bag

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path


@pytest.fixture(autouse=True)
def _alarm() -> Iterator[None]:
    def hung(signum: int, frame: Any) -> None:
        raise TimeoutError("blocked on a file that is not a regular file")

    previous = signal.signal(signal.SIGALRM, hung)
    signal.alarm(10)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _hostile_folder(root: Path) -> dict[str, Path]:
    """A folder with one good MCAP, one good bag directory, and every kind of non-regular file."""
    root.mkdir()
    good = write_json_mcap(root / "good.mcap").path
    bag = write_ros2_bag(root / "bag").path
    fifo = root / "x.mcap"
    os.mkfifo(fifo)
    zero = root / "zero.mcap"
    zero.symlink_to("/dev/zero")
    loop = root / "loop"
    loop.symlink_to(root)  # a folder leading back to its parent
    self_loop = root / "self.mcap"
    self_loop.symlink_to(self_loop)
    broken = root / "broken.bag"
    broken.symlink_to(root / "missing.bag")
    return {
        "good": good,
        "bag": bag,
        "fifo": fifo,
        "zero": zero,
        "loop": loop,
        "self": self_loop,
        "broken": broken,
    }


def test_search_keeps_the_good_logs_and_names_every_skipped_path(tmp_path: Path) -> None:
    paths = _hostile_folder(tmp_path / "in")
    search = search_logs([tmp_path / "in"])
    assert search.logs == [paths["bag"], paths["good"]]
    reasons = dict(search.skipped)
    assert reasons[paths["fifo"]] == "not a regular file (a FIFO)"
    assert reasons[paths["zero"]] == "not a regular file (a character device)"
    assert reasons[paths["self"]] == "symlink loop"
    assert reasons[paths["broken"]] == "broken symlink"
    assert reasons[paths["loop"]] == "folder already searched (a symlink leads back to it)"
    assert len(search.skipped) == 5
    assert all("\n" not in line for line in search.skipped_lines())
    assert find_logs([tmp_path / "in"]) == search.logs


@pytest.mark.parametrize("name", ["fifo", "zero", "self", "broken"])
def test_named_explicitly_it_is_skipped_not_opened(tmp_path: Path, name: str) -> None:
    path = _hostile_folder(tmp_path / "in")[name]
    search = search_logs([path])
    assert search.logs == []
    assert [p for p, _ in search.skipped] == [path]


@pytest.mark.parametrize("name", ["fifo", "zero", "self", "broken"])
def test_open_log_refuses_it_with_one_line(tmp_path: Path, name: str) -> None:
    path = _hostile_folder(tmp_path / "in")[name]
    with pytest.raises(LogReadError) as info:
        open_log(path)
    assert str(info.value).startswith(f"{path}: ")
    assert "\n" not in str(info.value)


def test_bag_directory_leaves_out_a_fifo_named_like_a_split(tmp_path: Path) -> None:
    log = write_ros2_bag(tmp_path / "bag")
    (storage,) = log.path.glob("*.mcap")
    os.mkfifo(log.path / "bag_1.mcap")
    with open_log(log.path) as src:
        assert sum(1 for _ in src.messages()) == log.total
        assert src.storage_files == [storage]


def test_inspect_reports_the_skipped_paths_and_the_good_logs(tmp_path: Path) -> None:
    _hostile_folder(tmp_path / "in")
    reports, errors = inspect_logs([tmp_path / "in"])
    assert len(reports) == 2
    assert len(errors) == 5
