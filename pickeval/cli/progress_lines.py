"""Progress as timestamped lines, for output that is not a terminal (a log file, journald, a CI log).

Rich bars redraw in place; written to a file they show nothing until the end, so a 20-minute
training step looks hung. Here every bar says when it starts, then a line each time it passes a
tenth of its total or ``every_s`` seconds went by without a line, and when it finishes::

    2026-12-22T01:02:03Z train shallow: started, 0/300
    2026-12-22T01:02:09Z train shallow: 30/300 validation logloss 0.241
    2026-12-22T01:03:40Z train shallow: finished 212/300 ok in 1 min 37 s

A line is one line whatever the names in it hold: control characters (a newline in a model name, a
terminal escape) are written as escapes (:func:`pickeval.config.plain_text.one_line`).
"""

from __future__ import annotations

import threading
import time
from datetime import UTC, datetime
from typing import TYPE_CHECKING

import typer

from pickeval.config.plain_text import one_line

if TYPE_CHECKING:
    from collections.abc import Callable
    from typing import IO

    from pickeval.engine import Progress

__all__ = ["EVERY_S", "LineProgress", "duration", "echo_line", "utc_stamp"]

EVERY_S = 30.0  # the longest a running bar stays silent
MIN_GAP_S = 1.0  # the shortest gap between two progress lines of one bar (start and finish aside)


def utc_stamp(moment: datetime | None = None) -> str:
    """``2026-12-22T01:02:03Z``: the time in UTC, to the second."""
    return (moment or datetime.now(UTC)).astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def echo_line(text: str, *, err: bool = False) -> None:
    """Print ``text`` as one line (control characters escaped): the lines a command prints about
    checkpoints and models, whose names may hold a newline, stay one line each in a log."""
    typer.echo(one_line(text), err=err)


def duration(seconds: float) -> str:
    """``4.2 s``, ``3 min 20 s``, ``1 h 02 min``."""
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, secs = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {secs:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class LineProgress:
    """A :class:`pickeval.engine.Progress` writing timestamped lines to ``stream``; this object is the
    top bar and :meth:`child` makes the others. ``clock`` (seconds) and ``now`` (the stamp) are
    the machine's unless a test gives its own."""

    def __init__(
        self,
        stream: IO[str],
        *,
        every_s: float = EVERY_S,
        clock: Callable[[], float] = time.monotonic,
        now: Callable[[], datetime] | None = None,
    ) -> None:
        self.stream = stream
        self.every_s = every_s
        self.clock = clock
        self.now = now or (lambda: datetime.now(UTC))
        self._lock = threading.Lock()
        self._top = _Line(self, "")

    def emit(self, text: str) -> None:
        with self._lock:
            self.stream.write(f"{utc_stamp(self.now())} {one_line(text)}\n")
            self.stream.flush()

    def start(self, total: int | None, description: str = "") -> None:
        self._top.start(total, description)

    def advance(self, n: int = 1, detail: str = "") -> None:
        self._top.advance(n, detail)

    def finish(self, detail: str = "") -> None:
        self._top.finish(detail)

    def child(self, description: str) -> Progress:
        return _Line(self, description)


class _Line:
    """One bar of a :class:`LineProgress`."""

    def __init__(self, owner: LineProgress, description: str) -> None:
        self.owner = owner
        self.description = description
        self.total: int | None = None
        self.done = 0
        self.started_at: float | None = None
        self.last_at = 0.0
        self.tenths = 0

    @property
    def _name(self) -> str:
        return self.description or "working"

    def _count(self) -> str:
        return f"{self.done}/{self.total}" if self.total is not None else str(self.done)

    def start(self, total: int | None, description: str = "") -> None:
        self.description = description or self.description
        self.total, self.done, self.tenths = total, 0, 0
        self.started_at = self.last_at = self.owner.clock()
        self.owner.emit(f"{self._name}: started" + (f", 0/{total}" if total is not None else ""))

    def advance(self, n: int = 1, detail: str = "") -> None:
        if self.started_at is None:
            self.start(None)
        self.done += n
        now = self.owner.clock()
        tenths = min(10 * self.done // self.total, 10) if self.total else self.tenths
        quiet = now - self.last_at
        if (tenths > self.tenths and quiet >= MIN_GAP_S) or quiet >= self.owner.every_s:
            self.last_at, self.tenths = now, tenths
            self.owner.emit(f"{self._name}: {self._count()}" + (f" {detail}" if detail else ""))

    def finish(self, detail: str = "") -> None:
        if self.started_at is None:
            self.start(None)
        assert self.started_at is not None
        took = duration(self.owner.clock() - self.started_at)
        self.owner.emit(
            f"{self._name}: finished {self._count()}" + (f" {detail}" if detail else "") + f" in {took}"
        )
        self.started_at = None

    def child(self, description: str) -> Progress:
        return self.owner.child(description)
