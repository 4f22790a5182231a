"""The executor: results in input order for any engine and worker count, progress from workers
delivered before each result, errors raised where the result is due, and early stops that stop."""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import pytest

from pickeval import engine
from pickeval.engine import NULL_PROGRESS, Engine, Progress
from pickeval.errors import EngineError

if TYPE_CHECKING:
    from collections.abc import Generator


@dataclass
class Recorder:
    """A Progress that remembers every call, and the calls of the children it made."""

    calls: list[tuple[str, object, object]] = field(default_factory=list)
    children: list[Recorder] = field(default_factory=list)

    def start(self, total: int | None, description: str = "") -> None:
        self.calls.append(("start", total, description))

    def advance(self, n: int = 1, detail: str = "") -> None:
        self.calls.append(("advance", n, detail))

    def finish(self, detail: str = "") -> None:
        self.calls.append(("finish", detail, None))

    def child(self, description: str) -> Progress:
        self.children.append(Recorder())
        return self.children[-1]

    def advanced(self) -> int:
        return sum(int(n) for kind, n, _ in self.calls if kind == "advance")  # type: ignore[call-overload]


def slower_first(task: int, *, progress: Progress) -> int:
    """Task 0 takes longest: with several workers, later tasks finish first."""
    time.sleep(0.05 * (4 - task))
    return task * task


def counting(task: int, *, progress: Progress) -> int:
    progress.start(task, f"task {task}")
    for _ in range(task):
        progress.advance(1, "step")
    return task


def failing(task: int, *, progress: Progress) -> int:
    if task == 2:
        msg = f"task {task} is broken"
        raise ArithmeticError(msg)
    return task


def sleeping(task: tuple[int, str], *, progress: Progress) -> int:
    index, folder = task
    (Path(folder) / f"{index}.pid").write_text(str(os.getpid()))
    time.sleep(0 if index == 0 else 30)
    return index


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_results_come_in_input_order_whatever_finishes_first(workers: int) -> None:
    results = list(engine.run(slower_first, [0, 1, 2, 3], workers=workers))
    assert results == [0, 1, 4, 9]


@pytest.mark.parametrize("workers", [1, 2])
def test_every_advance_of_a_task_reaches_its_bar_before_its_result(workers: int) -> None:
    tasks = [3000, 1, 0, 2500]
    bars = [Recorder() for _ in tasks]
    for index, result in enumerate(engine.run(counting, tasks, workers=workers, progress=bars)):
        assert result == tasks[index]
        assert bars[index].calls[0] == ("start", tasks[index], f"task {tasks[index]}")
        assert bars[index].advanced() == tasks[index]  # all of them, though coalesced
    # thousands of advances travel as a few coalesced messages
    assert len(bars[0].calls) < 100


def test_tasks_may_share_one_bar() -> None:
    bar = Recorder()
    assert list(engine.run(counting, [5, 7, 9], workers=2, progress=bar)) == [5, 7, 9]
    assert bar.advanced() == 21


def test_a_task_error_is_raised_when_its_result_is_due() -> None:
    results = engine.run(failing, [0, 1, 2, 3], workers=2)
    assert next(results) == 0
    assert next(results) == 1
    with pytest.raises(ArithmeticError, match="task 2 is broken"):
        next(results)


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie is dead, only not yet reaped


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_stopping_early_kills_the_running_workers(tmp_path: Path) -> None:
    tasks = [(i, str(tmp_path)) for i in range(4)]
    # engine.run is declared to return an Iterator; what it returns is a generator, whose close() is
    # what this test exercises.
    results = cast("Generator[int, None, None]", engine.run(sleeping, tasks, workers=2))
    assert next(results) == 0
    deadline = time.monotonic() + 10
    while len(list(tmp_path.glob("*.pid"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    pids = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    started = time.monotonic()
    results.close()  # as a `break` or an exception in the caller's loop does
    assert time.monotonic() - started < 10, "the close waited for the sleeping tasks"
    assert not any(_alive(pid) for pid in pids if pid != os.getpid())


def test_unknown_engines_and_worker_counts_are_engine_errors() -> None:
    assert Engine.parse("ray") is Engine.RAY
    with pytest.raises(EngineError, match="engines: local, ray"):
        Engine.parse("dask")
    with pytest.raises(EngineError, match="at least 1"):
        engine.run(counting, [1], workers=0)
    with pytest.raises(ValueError, match="2 progress bars for 1 tasks"):
        engine.run(counting, [1], progress=[NULL_PROGRESS, NULL_PROGRESS])


def test_ingest_options_refuse_an_unknown_engine() -> None:
    from pickeval.ingest.pipeline import IngestOptions

    assert IngestOptions(engine="ray").engine is Engine.RAY
    with pytest.raises(EngineError):
        IngestOptions(engine="threads")


def test_a_parallel_fleet_writes_the_same_logs_as_one_cell_after_the_other(tmp_path: Path) -> None:
    from pickeval.sim.config import load_cell_config
    from pickeval.sim.fleet import fleet_configs, simulate

    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=2)
    bar = Recorder()
    one = simulate(configs, tmp_path / "one", scenes=3)
    two = simulate(configs, tmp_path / "two", scenes=3, workers=2, progress=bar)
    assert [s.cell_id for s in two] == [c.cell_id for c in configs]
    assert [(s.scenes, s.outcomes, s.first_ns) for s in two] == [
        (s.scenes, s.outcomes, s.first_ns) for s in one
    ]
    assert bar.calls[0] == ("start", 6, "simulate") and bar.advanced() == 6
    files_one = sorted(p.relative_to(tmp_path / "one") for p in (tmp_path / "one").rglob("*") if p.is_file())
    files_two = sorted(p.relative_to(tmp_path / "two") for p in (tmp_path / "two").rglob("*") if p.is_file())
    assert files_one == files_two
    for rel in files_one:
        if rel.suffix == ".mcap":
            assert (tmp_path / "one" / rel).read_bytes() == (tmp_path / "two" / rel).read_bytes(), rel


def _live_children() -> set[int]:
    own = str(os.getpid())
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[1] == own and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc")
def test_a_failed_commit_stops_the_ingest_workers_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pickeval.ingest.commit import LakeCommitter
    from pickeval.ingest.pipeline import IngestOptions, ingest
    from tests.support.cell_logs import START_NS, any_size_map, write_cell_log

    for i in range(6):
        write_cell_log(tmp_path / "logs" / f"bag-{i}", scenes=2, start_ns=START_NS + i * 10**12)

    def disk_full(self: LakeCommitter, result: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(LakeCommitter, "commit", disk_full)
    before = _live_children()
    options = IngestOptions(topic_map=any_size_map(), workers=2)
    with pytest.raises(OSError, match="No space left"):
        ingest([tmp_path / "logs"], tmp_path / "lake", options=options)
    assert _live_children() <= before  # no worker left reading the other sources


def test_a_ray_address_without_the_ray_engine_is_a_usage_error(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from pickeval.cli import app

    command = ["ingest", str(tmp_path), "--lake", str(tmp_path / "lake"), "--ray-address", "127.0.0.1:6379"]
    done = CliRunner().invoke(app, command)
    assert done.exit_code == 2
    assert done.output.strip() == (
        "error: --ray-address 127.0.0.1:6379: only the Ray engine joins a cluster; add --engine ray"
    )
    assert "RAY_ADDRESS" not in os.environ


def test_ray_is_joined_as_the_cluster_is_and_started_with_the_workers_asked_for(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.delenv(engine.RAY_ADDRESS, raising=False)
    assert engine.ray_address() is None
    assert engine.ray_init_options(3, None)["num_cpus"] == 3
    monkeypatch.setenv(engine.RAY_ADDRESS, "local")  # Ray's word for a new local instance
    assert engine.ray_address() is None
    monkeypatch.setenv(engine.RAY_ADDRESS, " head:6379 ")
    assert engine.ray_address() == "head:6379"
    joined = engine.ray_init_options(3, "head:6379")
    assert joined["address"] == "head:6379"
    assert "num_cpus" not in joined  # Ray refuses it when joining a cluster
    assert joined["runtime_env"]["py_modules"] == [str(engine.package_dir())]
    assert (engine.package_dir() / "engine.py").is_file()
