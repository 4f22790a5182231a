"""Where the per-source tasks run: in this process, in a process pool (default), or on Ray.

Every engine runs the same picklable function on the same picklable tasks and yields
``(task_index, result)`` as tasks finish. Progress of a running task (messages read of messages
expected) reaches the caller through ``on_progress(task_index, done, total)``; from pool workers it
travels over a queue, so a bar moves while its source is read.
"""

from __future__ import annotations

import multiprocessing
import queue as queue_module
import sys
import time
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import TYPE_CHECKING, Any

from pickeval.errors import EngineError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Sequence

ENGINES = ("local", "ray")
PROGRESS_INTERVAL_S = 0.2


def run_tasks(
    fn: Callable[..., Any],
    tasks: Sequence[Any],
    *,
    workers: int,
    engine: str = "local",
    on_progress: Callable[[int, int, int], None] | None = None,
    on_started: Callable[[], None] | None = None,
) -> Iterator[tuple[int, Any]]:
    """Run ``fn(task, progress=...)`` for every task; yield ``(task.index, result)`` as they finish.

    ``local`` with one worker runs in this process (no start-up cost, plain tracebacks); with more, a
    process pool. ``on_started`` is called once the workers exist: a caller that runs threads of its
    own (a progress display) starts them there, after the pool has forked.
    """
    started = on_started or (lambda: None)
    if workers < 1:
        msg = f"workers must be at least 1, got {workers}"
        raise ValueError(msg)
    if engine == "ray":
        yield from _run_ray(fn, tasks, workers=workers, on_started=started)
    elif engine != "local":
        msg = f"unknown engine {engine!r}; engines: {', '.join(ENGINES)}"
        raise ValueError(msg)
    elif workers == 1 or len(tasks) <= 1:
        started()
        for task in tasks:
            report = _throttled(task.index, on_progress)
            yield task.index, fn(task, progress=report)
    else:
        yield from _run_pool(fn, tasks, workers=workers, on_progress=on_progress, on_started=started)


def _throttled(
    index: int, on_progress: Callable[[int, int, int], None] | None
) -> Callable[[int, int], None] | None:
    if on_progress is None:
        return None
    last = [0.0]

    def report(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] >= PROGRESS_INTERVAL_S or done >= total:
            last[0] = now
            on_progress(index, done, total)

    return report


# --- process pool -----------------------------------------------------------------------------------
_worker_queue: Any = None


def _init_worker(progress_queue: Any) -> None:
    global _worker_queue  # one queue per worker process, set once at its start
    _worker_queue = progress_queue


def _pool_call(fn: Callable[..., Any], task: Any) -> Any:
    q = _worker_queue

    def put(index: int, done: int, total: int) -> None:
        if q is not None:
            q.put((index, done, total))

    return fn(task, progress=_throttled(task.index, put))


def _run_pool(
    fn: Callable[..., Any],
    tasks: Sequence[Any],
    *,
    workers: int,
    on_progress: Callable[[int, int, int], None] | None,
    on_started: Callable[[], None],
) -> Iterator[tuple[int, Any]]:
    ctx = multiprocessing.get_context(start_method())
    progress_queue = ctx.Queue()
    futures: dict[Future[Any], int] = {}
    with ProcessPoolExecutor(
        max_workers=min(workers, len(tasks)),
        mp_context=ctx,
        initializer=_init_worker,
        initargs=(progress_queue,),
    ) as pool:
        for task in tasks:
            futures[pool.submit(_pool_call, fn, task)] = task.index  # the first submit forks the workers
        on_started()
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=PROGRESS_INTERVAL_S, return_when=FIRST_COMPLETED)
            _drain(progress_queue, on_progress)
            for future in done:
                yield futures[future], future.result()
        _drain(progress_queue, on_progress)


def start_method() -> str:
    """``fork`` on Linux, ``spawn`` elsewhere.

    Forked workers inherit the imported pyarrow, OpenCV and rosbags: two start in 0.02 s, against
    0.8 s for a forkserver or spawn that imports them again, which on small ingests cost more than
    the parallelism gained. Forking is safe here because the pool forks before the caller starts
    threads of its own (``on_started``), workers use no lock of the parent, and Arrow re-creates its
    thread pools after a fork. macOS and Windows do not fork safely, so they spawn.
    """
    return "fork" if sys.platform == "linux" else "spawn"


def _drain(progress_queue: Any, on_progress: Callable[[int, int, int], None] | None) -> None:
    while True:
        try:
            index, done, total = progress_queue.get_nowait()
        except queue_module.Empty:
            return
        if on_progress is not None:
            on_progress(index, done, total)


# --- ray --------------------------------------------------------------------------------------------
def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def _run_ray(
    fn: Callable[..., Any], tasks: Sequence[Any], *, workers: int, on_started: Callable[[], None]
) -> Iterator[tuple[int, Any]]:
    try:
        import ray
    except ImportError as err:
        msg = "engine 'ray' needs Ray: pip install 'pickeval[ray]' (or use --engine local)"
        raise EngineError(msg) from err
    started_here = not ray.is_initialized()
    if started_here:
        # Joins the cluster named by RAY_ADDRESS when set, else starts a local one with `workers` CPUs.
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, ignore_reinit_error=True)
    try:
        remote = ray.remote(num_cpus=1)(_ray_call)
        refs = {remote.remote(fn, task): task.index for task in tasks}
        on_started()
        pending = list(refs)
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield refs[ref], ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()


def _ray_call(fn: Callable[..., Any], task: Any) -> Any:
    return fn(task, progress=None)
