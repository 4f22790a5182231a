"""What this machine gives parallel work, measured the same way by every parallel benchmark.

- :func:`spin_times`: one CPU-bound spin alone and two at once in two processes; the machine's
  two-process ratio (:func:`two_process_ratio`) is the ceiling a 2-worker run is read against.
- :func:`cpu_seconds`: CPU time of this process and of the children it has reaped (a pool's
  workers), so a run's CPU seconds can be set beside its wall time.
"""

from __future__ import annotations

import os
import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import multiprocessing.pool


def cpu_seconds() -> float:
    """CPU seconds of this process and of its children that have ended (a pool's workers)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def spin(_: int) -> float:
    """Seconds of a fixed CPU-bound loop (pure interpreter work, no memory traffic)."""
    started = time.perf_counter()
    total = 0
    for i in range(5_000_000):
        total += i
    return time.perf_counter() - started


def spin_times(pool: multiprocessing.pool.Pool) -> tuple[float, float]:
    """Seconds of one spin alone, and of two at once in two processes of ``pool``."""
    started = time.perf_counter()
    pool.map(spin, [0])
    alone = time.perf_counter() - started
    started = time.perf_counter()
    pool.map(spin, [0, 0])
    return alone, time.perf_counter() - started


def two_process_ratio(spins: list[tuple[float, float]]) -> tuple[float, list[float]]:
    """How much faster two spins run in two processes than one after the other: from the fastest
    single and the fastest pair (a ratio of two disturbed rounds can exceed 2), and per round."""
    best = 2 * min(a for a, _ in spins) / min(b for _, b in spins)
    return best, [2 * a / b for a, b in spins]
