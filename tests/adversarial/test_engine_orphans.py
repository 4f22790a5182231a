"""A parent killed with SIGKILL takes its pool workers with it.

Before, the workers of a killed ``pickeval ingest --workers 2`` lived on forever (blocked on their
task queue, a few hundred MB each), held the parent's stdout open (``pickeval ingest ... | grep``
never ended) and could go on writing. Each test builds that situation in a subprocess, kills only the
parent (as the OOM killer or ``kill -9 <pid>`` does; a terminal's Ctrl-C reaches the whole group),
then checks the workers are gone and the pipes closed within a few seconds.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from pickeval import engine
from pickeval.lake.layout import MANIFEST_FILE, STAGING
from tests.support.cell_logs import write_cell_log

if TYPE_CHECKING:
    from pickeval.engine import Progress

ROOT = Path(__file__).resolve().parents[2]
GONE_WITHIN_S = 5.0

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads /proc")


def noisy_sleeper(task: tuple[int, str], *, progress: Progress) -> int:
    """Says where it runs, prints to the inherited stdout and stderr, then sleeps."""
    index, folder = task
    print(f"worker {index} noise", flush=True)
    print(f"worker {index} noise", file=sys.stderr, flush=True)
    (Path(folder) / f"{index}.pid").write_text(str(os.getpid()))
    time.sleep(60)
    return index


def pool_main(folder: str) -> None:
    """The parent: a 2-worker pool on tasks that sleep (run in a subprocess by the test)."""
    print("parent ready", flush=True)
    list(engine.run(noisy_sleeper, [(i, folder) for i in range(4)], workers=2))


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"  # a zombie is dead, only not yet reaped


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError):
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


class _Reader(threading.Thread):
    """Reads a pipe to its end; ``closed`` is set once every writer has closed it."""

    def __init__(self, pipe: object) -> None:
        super().__init__(daemon=True)
        self.pipe = pipe
        self.data = b""
        self.closed = threading.Event()
        self.start()

    def run(self) -> None:
        while chunk := os.read(self.pipe.fileno(), 65536):  # type: ignore[attr-defined]
            self.data += chunk
        self.closed.set()


def _wait(condition: object, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return True
        time.sleep(0.05)
    return bool(condition())  # type: ignore[operator]


def _kill_parent_and_check(process: subprocess.Popen[bytes], workers: list[int]) -> tuple[bytes, bytes]:
    out, err = _Reader(process.stdout), _Reader(process.stderr)
    try:
        assert workers, "no worker processes to test with"
        os.kill(process.pid, signal.SIGKILL)  # the parent alone
        process.wait()
        assert _wait(lambda: not any(_alive(pid) for pid in workers), GONE_WITHIN_S), (
            f"workers {[p for p in workers if _alive(p)]} outlived their parent"
        )
        assert out.closed.wait(GONE_WITHIN_S), "stdout still open after the parent died"
        assert err.closed.wait(GONE_WITHIN_S), "stderr still open after the parent died"
        return out.data, err.data
    finally:
        for pid in workers:  # whatever the outcome, leave no process behind
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _start(command: list[str]) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_pool_workers_die_with_a_killed_parent_and_release_its_pipes(tmp_path: Path) -> None:
    code = f"from tests.adversarial.test_engine_orphans import pool_main; pool_main({str(tmp_path)!r})"
    process = _start([sys.executable, "-c", code])
    assert _wait(lambda: len(list(tmp_path.glob("*.pid"))) == 2, 30), "the workers never started"
    workers = [int(p.read_text()) for p in tmp_path.glob("*.pid")]
    assert set(workers) <= set(_children(process.pid))
    out, err = _kill_parent_and_check(process, workers)
    assert b"parent ready" in out
    assert b"noise" not in out + err  # a worker's prints never reach the parent's terminal


@pytest.mark.slow
def test_a_killed_ingest_leaves_no_worker_and_no_commit_behind(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    for i in range(4):
        start = 1_767_268_800_000_000_000 + i * 10**12
        write_cell_log(logs / f"cell-{i}" / "bag", scenes=8, start_ns=start, width=612, height=512)
    lake = tmp_path / "lake"
    command = [sys.executable, "-m", "pickeval.cli", "ingest", str(logs), "--lake", str(lake)]
    process = _start([*command, "--workers", "2"])
    staged = lambda: any((lake / STAGING).rglob("*.parquet"))  # noqa: E731 - a worker is writing
    assert _wait(staged, 60), f"ingest ended before its workers staged anything: {process.poll()}"
    workers = _children(process.pid)
    _kill_parent_and_check(process, workers)
    manifest = lake / MANIFEST_FILE
    committed = manifest.read_bytes() if manifest.exists() else None
    files = sorted(p for p in lake.rglob("*") if STAGING not in p.parts)
    time.sleep(1.0)  # had a worker survived, or committed on its own, it would show by now
    assert (manifest.read_bytes() if manifest.exists() else None) == committed
    assert sorted(p for p in lake.rglob("*") if STAGING not in p.parts) == files
