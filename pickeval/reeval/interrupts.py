"""Stopping a pass cleanly: SIGTERM (a scheduler stopping the job) and SIGINT (Ctrl-C) end a pass
between writes, never inside one.

While :func:`stoppable` is active, either signal raises :class:`PassInterrupted` where the pass is,
except inside :func:`deferred` (evaluating one checkpoint and recording it), where it is held until the
block ends: an evaluation and its registry row are written together or not at all, so a stopped pass
leaves nothing a later pass would redo twice. Without it, SIGTERM would end the process at once with
exit 143 and no word. Signal handlers can only be set in the main thread; elsewhere (a pass run by a
thread of a scheduler) the signals keep their handlers and the pass runs unguarded.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator
    from types import FrameType

__all__ = ["PassInterrupted", "deferred", "stoppable"]

_SIGNALS = (signal.SIGTERM, signal.SIGINT)


class PassInterrupted(KeyboardInterrupt):
    """A pass stopped by a signal; its message (one line) says what was kept."""

    def __init__(self, signum: int, message: str = "") -> None:
        self.signum = signum
        self.signal_name = signal.Signals(signum).name
        self.told = bool(message)  # whether the message says where the pass stood
        # Outside a write (writes defer the signal), so nothing was half-written.
        super().__init__(message or f"{self.signal_name}: stopped; nothing was being written")

    def __reduce__(self) -> tuple[type[PassInterrupted], tuple[int, str]]:
        return (PassInterrupted, (self.signum, str(self)))


class _Guard:
    def __init__(self) -> None:
        self.active = False
        self.pid = os.getpid()
        self.deferring = 0
        self.pending: int | None = None

    def handle(self, signum: int, frame: FrameType | None) -> None:
        if os.getpid() != self.pid:
            # A forked scoring worker inherited the handler: it dies as it would have (the pass is
            # the parent's to stop; it kills its workers).
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        if self.deferring:
            self.pending = signum
            return
        raise PassInterrupted(signum)


_GUARD = _Guard()


@contextlib.contextmanager
def stoppable() -> Iterator[None]:
    """SIGTERM and SIGINT raise :class:`PassInterrupted` inside this block (main thread only; nests)."""
    if threading.current_thread() is not threading.main_thread() or _GUARD.active:
        yield  # elsewhere unguarded; nested, the outer block guards
        return
    previous = {s: signal.getsignal(s) for s in _SIGNALS}
    for s in _SIGNALS:
        signal.signal(s, _GUARD.handle)
    _GUARD.active, _GUARD.pid = True, os.getpid()
    try:
        yield
    finally:
        _GUARD.active = False
        _GUARD.pending = None
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold SIGTERM and SIGINT until this block ends, then raise :class:`PassInterrupted`."""
    _GUARD.deferring += 1
    try:
        yield
    finally:
        _GUARD.deferring -= 1
    if not _GUARD.deferring and _GUARD.pending is not None:
        signum, _GUARD.pending = _GUARD.pending, None
        raise PassInterrupted(signum)
