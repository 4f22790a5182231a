"""Where work runs, and how it reports progress: one executor and one progress protocol for every layer.

:func:`run` calls a picklable ``fn(task, progress=...)`` on every task and yields the results **in
input order**, whatever order the workers finish in and whatever their number, so a caller that
commits results (the ingest) commits the same thing for 1 or 8 workers. Engines:

- ``local`` with one worker (or one task): in this process, plain tracebacks, no start-up cost;
- ``local`` with more: a pool of forked processes (:func:`start_method`), bound to this process:
  they die with it, even on ``kill -9`` (:func:`_bind_to_parent`), never write to its terminal,
  run OpenCV on one thread, and are killed when the caller closes the results early;
- ``ray``: Ray tasks, on the cluster named by ``RAY_ADDRESS`` (joined as it is, this process's
  pickeval shipped to its workers: :func:`ray_init_options`) or on a local instance of ``workers`` CPUs.

A :class:`Progress` is a bar: ``start(total, description)``, ``advance(n, detail)``, ``finish(detail)``,
and ``child(description)`` for a bar of its own per part of the work (an ingest source). A task
reports to its bar from wherever it runs: in a pool worker its calls travel to this process as
messages, coalesced to a few per second; on Ray they come back with the result. Library code only
ever calls a ``Progress``; drawing it (rich, in :mod:`pickeval.cli.console`) is the caller's business.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from pickeval.errors import EngineError

if TYPE_CHECKING:
    from collections.abc import Callable, Generator

T = TypeVar("T")
R = TypeVar("R")

PROGRESS_INTERVAL_S = 0.2  # how often a task's advances reach its bar; a bar redraws no faster
PARENT_POLL_S = 0.5  # how soon a worker whose parent died notices it, where PDEATHSIG is missing


class Engine(StrEnum):
    LOCAL = "local"
    RAY = "ray"

    @classmethod
    def parse(cls, value: str) -> Engine:
        """The engine named ``value``; :class:`EngineError` naming the engines otherwise."""
        try:
            return cls(value)
        except ValueError:
            msg = f"unknown engine {value!r}; engines: {', '.join(cls)}"
            raise EngineError(msg) from None


# --- progress ---------------------------------------------------------------------------------------
class Progress(Protocol):
    """A progress bar, as the library sees it. Every method may be called from any task."""

    def start(self, total: int | None, description: str = "") -> None:
        """(Re)start the bar: ``total`` steps (None: unknown), labelled ``description``."""

    def advance(self, n: int = 1, detail: str = "") -> None:
        """``n`` more steps done; ``detail`` (when given) says what is being worked on."""

    def finish(self, detail: str = "") -> None:
        """The work is done; ``detail`` is its outcome (``ok``, ``failed``...)."""

    def child(self, description: str) -> Progress:
        """A bar of its own for one part of the work, shown with this one."""


class NullProgress:
    """A :class:`Progress` that shows nothing: the default of every library function."""

    def start(self, total: int | None, description: str = "") -> None:
        pass

    def advance(self, n: int = 1, detail: str = "") -> None:
        pass

    def finish(self, detail: str = "") -> None:
        pass

    def child(self, description: str) -> Progress:
        return self


NULL_PROGRESS = NullProgress()

# An event is (task index, method, argument, argument): what a task called on its bar.
_Event = tuple[int, str, Any, Any]


class _Relay:
    """The :class:`Progress` a task gets: turns its calls into events for ``send``, coalescing
    advances so a task that advances per message sends a few events a second, not thousands."""

    def __init__(self, index: int, send: Callable[[_Event], None]) -> None:
        self.index = index
        self.send = send
        self.pending = 0
        self.detail = ""
        self.last = time.monotonic()

    def start(self, total: int | None, description: str = "") -> None:
        self.flush()
        self.send((self.index, "start", total, description))

    def advance(self, n: int = 1, detail: str = "") -> None:
        self.pending += n
        self.detail = detail or self.detail
        if time.monotonic() - self.last >= PROGRESS_INTERVAL_S:
            self.flush()

    def finish(self, detail: str = "") -> None:
        self.flush()
        self.send((self.index, "finish", detail, None))

    def child(self, description: str) -> Progress:
        # Bars are made where they are drawn: a task in another process has none to add to.
        return NULL_PROGRESS

    def flush(self) -> None:
        if self.pending or self.detail:
            self.send((self.index, "advance", self.pending, self.detail))
            self.pending, self.detail = 0, ""
        self.last = time.monotonic()


def _deliver(bars: Sequence[Progress], event: _Event) -> None:
    index, method, a, b = event
    bar = bars[index]
    if method == "start":
        bar.start(a, b)
    elif method == "advance":
        bar.advance(a, b)
    else:
        bar.finish(a)


# --- the executor -----------------------------------------------------------------------------------
def run(
    fn: Callable[..., R],
    tasks: Sequence[T],
    *,
    workers: int = 1,
    engine: Engine | str = Engine.LOCAL,
    progress: Progress | Sequence[Progress] = NULL_PROGRESS,
    spawn: bool = False,
) -> Generator[R, None, None]:
    """Yield ``fn(task, progress=bar)`` for every task, in the order of ``tasks``.

    ``progress`` is one bar that every task reports to (tasks sharing it only ``advance`` it), or
    one bar per task. ``fn`` and the tasks must be picklable (module-level functions, dataclasses).
    Workers run OpenCV on one thread (one process per core); tasks run here keep the caller's setting.
    A task's exception is raised here, with its traceback, when its result is due. Closing the
    generator early stops the workers, unfinished tasks included: a loop whose body may raise runs
    in ``with contextlib.closing(run(...))``, else the workers go on until the generator is freed.
    ``spawn`` starts local workers as fresh interpreters instead of forks, for tasks whose libraries
    do not survive a fork: an OpenMP runtime (XGBoost's) that ran in this process before the fork
    leaves the child waiting forever on threads the fork did not copy.
    """
    kind = Engine.parse(engine)
    if workers < 1:
        msg = f"workers must be at least 1, got {workers}"
        raise EngineError(msg)
    if isinstance(progress, Sequence):
        bars = list(progress)
        if len(bars) != len(tasks):
            msg = f"{len(bars)} progress bars for {len(tasks)} tasks"
            raise ValueError(msg)
    else:
        bars = [progress] * len(tasks)
    if kind is Engine.RAY:
        return _run_ray(fn, tasks, bars, workers)
    if workers == 1 or len(tasks) <= 1:
        return _run_here(fn, tasks, bars)
    return _run_pool(fn, tasks, bars, min(workers, len(tasks)), "spawn" if spawn else start_method())


def _run_here(fn: Callable[..., R], tasks: Sequence[T], bars: Sequence[Progress]) -> Generator[R, None, None]:
    for index, task in enumerate(tasks):
        relay = _Relay(index, lambda event: _deliver(bars, event))
        result = fn(task, progress=relay)
        relay.flush()  # before the caller sees the result, as from a worker
        yield result


# --- process pool -----------------------------------------------------------------------------------
def start_method() -> str:
    """``fork`` on Linux, ``spawn`` elsewhere.

    Forked workers inherit the imported pyarrow, OpenCV and rosbags: two start in 0.02 s, against
    0.8 s for a forkserver or spawn that imports them again, which on small runs cost more than the
    parallelism gained. A forked worker touches nothing of the parent's but the task it is sent: it
    gets stdio objects of its own (:func:`_init_worker`), so a lock a parent thread (a progress bar
    redrawing) held at the fork is never waited on; Arrow re-creates its thread pools after a fork.
    macOS and Windows do not fork safely, so they spawn.
    """
    return "fork" if sys.platform == "linux" else "spawn"


_events: Any = None  # the worker's end of the progress queue, set by _init_worker


def _init_worker(parent: int, events: Any) -> None:
    global _events  # one per worker process, set once at its start
    _events = events
    _bind_to_parent(parent)
    # Committing, printing and Ctrl-C are the parent's: a worker neither holds the terminal (a
    # `| grep` would wait for it) nor dies half-way on its own at a SIGINT to the process group.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    null = os.open(os.devnull, os.O_RDWR)
    for fd in (0, 1, 2):
        os.dup2(null, fd)
    os.close(null)
    sys.stdin = open(0, closefd=False)  # noqa: SIM115 - the process's stdio, open for its lifetime
    sys.stdout = open(1, "w", closefd=False)  # noqa: SIM115
    sys.stderr = open(2, "w", closefd=False)  # noqa: SIM115
    _single_threaded_opencv()


def _bind_to_parent(parent: int) -> None:
    """Die with the parent: the kernel kills this process when the parent dies (Linux), and a thread
    watching the parent's pid does where the kernel cannot (elsewhere, or a parent already gone)."""
    if sys.platform == "linux":
        with contextlib.suppress(OSError, AttributeError):
            pr_set_pdeathsig = 1
            ctypes.CDLL(None, use_errno=True).prctl(pr_set_pdeathsig, signal.SIGKILL, 0, 0, 0)

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os.kill(os.getpid(), signal.SIGKILL)

    if os.getppid() != parent:  # died between the fork and the prctl: no signal will come
        os.kill(os.getpid(), signal.SIGKILL)
    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _pool_call(fn: Callable[..., R], task: Any, index: int) -> R:
    relay = _Relay(index, _events.put)
    try:
        return fn(task, progress=relay)
    finally:
        # Sent before the result: SimpleQueue.put writes to the pipe before returning, so the parent
        # has every event of a task in its queue by the time it sees the task's result.
        relay.flush()


def _single_threaded_opencv() -> None:
    """One process per core: OpenCV's own threads in a worker would only compete with the others.

    A forked worker inherits one thread from :func:`_run_pool` and must not set it itself: with the
    parent's thread pool alive at the fork, ``cv2.setNumThreads`` in the child waits forever for
    threads the fork did not copy. Spawned and Ray workers start without a pool and set it here."""
    import cv2

    if cv2.getNumThreads() != 1:
        cv2.setNumThreads(1)


def _run_pool(
    fn: Callable[..., R], tasks: Sequence[T], bars: Sequence[Progress], workers: int, method: str
) -> Generator[R, None, None]:
    ctx = multiprocessing.get_context(method)
    events = ctx.SimpleQueue()
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(os.getpid(), events),
    )
    completed = False
    try:
        import cv2

        threads = cv2.getNumThreads()
        cv2.setNumThreads(1)  # for the workers, which the first submit forks (_single_threaded_opencv)
        try:
            futures = [pool.submit(_pool_call, fn, task, i) for i, task in enumerate(tasks)]
        finally:
            cv2.setNumThreads(threads)
        for future in futures:
            while True:
                try:
                    result = future.result(timeout=PROGRESS_INTERVAL_S)
                    break
                except TimeoutError:
                    _drain(events, bars)  # other tasks move on while this one is awaited
            _drain(events, bars)
            yield result
        completed = True
    finally:
        if completed:
            pool.shutdown(wait=True)
        else:
            _stop(pool)
        events.close()


def _drain(events: Any, bars: Sequence[Progress]) -> None:
    while not events.empty():
        _deliver(bars, events.get())


def _stop(pool: ProcessPoolExecutor) -> None:
    """Stop a pool whose results are no longer wanted: queued tasks are dropped and running ones
    killed rather than awaited (an ingest interrupted mid-source would otherwise read it to the end)."""
    # ProcessPoolExecutor (3.11) has no public way to stop a running task: its processes are kept here.
    processes = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.kill()
    for process in processes:
        process.join(timeout=5)
    pool.shutdown(wait=True)


# --- ray --------------------------------------------------------------------------------------------
def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _ray_call(fn: Callable[..., R], task: Any, index: int) -> tuple[R, list[_Event]]:
    _single_threaded_opencv()
    events: list[_Event] = []
    relay = _Relay(index, events.append)
    try:
        return fn(task, progress=relay), events
    finally:
        relay.flush()


RAY_ADDRESS = "RAY_ADDRESS"
"""The environment variable naming the Ray cluster to join (Ray's own; ``--ray-address`` sets it)."""

RAY_NODE_NEEDS = (
    "each Ray node needs the Python and Ray versions of this one and pickeval's dependencies "
    "(pip install 'pickeval[ray]'); pickeval's own code is shipped with the tasks"
)
"""What a node of a joined cluster must have installed: the one line docs and errors quote."""

_SHIPPED_EXCLUDES = ["__pycache__", "*.pyc"]


def package_dir() -> Path:
    """The folder of the pickeval package this process runs: what a joined cluster's workers get."""
    return Path(__file__).resolve().parent


def ray_address() -> str | None:
    """The Ray cluster to join (``RAY_ADDRESS``), or None to start a local instance. ``local`` is
    Ray's word for a new local instance too."""
    address = os.environ.get(RAY_ADDRESS, "").strip()
    return None if address in ("", "local") else address


def ray_init_options(workers: int, address: str | None) -> dict[str, Any]:
    """The ``ray.init`` arguments for ``workers`` tasks at once.

    A local instance is started with ``workers`` CPUs. A cluster is joined as it is: its nodes say
    how many CPUs they have (Ray refuses ``num_cpus`` when joining), and its workers run the code of
    this process, shipped as a ``py_modules`` runtime environment, not whatever pickeval (if any) a
    node has installed: a driver and workers of two versions would write two formats into one lake.
    """
    if address is None:
        return {"num_cpus": workers, "include_dashboard": False, "log_to_driver": False}
    shipped = {"py_modules": [str(package_dir())], "excludes": _SHIPPED_EXCLUDES}
    return {"address": address, "runtime_env": shipped, "log_to_driver": False}


JOIN_TIMEOUT_S = 5.0  # how long the head's port may take to answer before the address is refused


def _unreachable(address: str) -> str | None:
    """Why nothing answers at ``address`` (host:port or ray://host:port), or None when its port
    takes a connection. Ray itself retries a dead address for minutes before it gives up."""
    if address == "auto":  # Ray's word for the cluster started on this machine: Ray finds it
        return None
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        return "not host:port (head:6379) or ray://host:port"
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=JOIN_TIMEOUT_S).close()
    except OSError as err:
        return f"nothing answers at {host}:{port}: {err.strerror or err}"
    return None


def _init_ray(ray: Any, workers: int) -> None:
    address = ray_address()
    why = _unreachable(address) if address is not None else None
    if why is not None:
        msg = (
            f"{RAY_ADDRESS}={address}: cannot join the Ray cluster there ({why}); start it "
            f"(`ray start --head`), fix --ray-address / {RAY_ADDRESS}, or unset it for a local instance"
        )
        raise EngineError(msg)
    try:
        ray.init(**ray_init_options(workers, address))
    except (ConnectionError, ValueError, RuntimeError) as err:
        if address is None:
            raise
        reason = " ".join(str(err).split())[:300]
        msg = (
            f"{RAY_ADDRESS}={address}: cannot join the Ray cluster there ({reason}); start it "
            f"(`ray start --head`), fix --ray-address / {RAY_ADDRESS}, or unset it for a local instance"
        )
        raise EngineError(msg) from err


def _ray_result(ray: Any, ref: Any) -> Any:
    """The result of the task of ``ref``; a node that cannot run pickeval's code is an
    :class:`EngineError` that says what each node needs (any other failure is the task's own)."""
    try:
        return ray.get(ref)
    except ImportError as err:  # Ray raises the task's error as an instance of its own type too
        cause = getattr(err, "cause", err)
        module = getattr(cause, "name", None) or "a module"
        msg = f"a Ray task could not import {module}: {RAY_NODE_NEEDS}"
        raise EngineError(msg) from err
    except ray.exceptions.RuntimeEnvSetupError as err:
        reason = " ".join(str(err).split())[:200]
        msg = f"Ray could not set up pickeval's code on a node ({reason}): {RAY_NODE_NEEDS}"
        raise EngineError(msg) from err


def _run_ray(
    fn: Callable[..., R], tasks: Sequence[T], bars: Sequence[Progress], workers: int
) -> Generator[R, None, None]:
    try:
        import ray
    except ImportError as err:
        msg = "engine 'ray' needs Ray: pip install 'pickeval[ray]' (or use --engine local)"
        raise EngineError(msg) from err
    started_here = not ray.is_initialized()
    if started_here:
        # Joins the cluster named by RAY_ADDRESS when set, else starts a local one with `workers` CPUs.
        _init_ray(ray, workers)
    yield from _ray_results(ray, fn, tasks, bars, started_here=started_here)


def _ray_results(
    ray: Any, fn: Callable[..., R], tasks: Sequence[T], bars: Sequence[Progress], *, started_here: bool
) -> Generator[R, None, None]:
    pending: list[Any] = []  # the tasks not finished yet
    completed = False
    try:
        remote: Any = ray.remote(num_cpus=1, max_retries=0)(_ray_call)
        refs = [remote.remote(fn, task, i) for i, task in enumerate(tasks)]
        index_of = {ref: i for i, ref in enumerate(refs)}
        finished: dict[int, Any] = {}
        pending, next_index = list(refs), 0
        while next_index < len(refs):
            if next_index not in finished:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    # A task's progress comes back with its result: replayed as each task ends.
                    result, task_events = _ray_result(ray, ref)
                    for event in task_events:
                        _deliver(bars, event)
                    finished[index_of[ref]] = result
                continue
            yield finished.pop(next_index)
            next_index += 1
        completed = True
    finally:
        if not completed:
            # Only the unfinished ones: a forced cancel of a task that has ended (one that failed)
            # can abort this process in Ray's core worker ("complete task that was not pending").
            for ref in pending:
                with contextlib.suppress(Exception):  # one that ended meanwhile cannot be cancelled
                    ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()
