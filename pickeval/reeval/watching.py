"""Passes on an interval (`pickeval reeval --watch`), and their log as an operator reads it: every line
stamped with the time, each checkpoint named when it changes (not every pass), one status line per
pass. A watch outlives the errors of its passes (a lock held, a damaged lake file, a split not there
yet, a bug): each is one line and the next pass runs; only SIGTERM or Ctrl-C end it."""

from __future__ import annotations

import math
import time
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from pickeval.errors import ConfigError, PickevalError
from pickeval.reeval.interrupts import PassInterrupted, stoppable
from pickeval.reeval.job import reevaluate

if TYPE_CHECKING:
    from collections.abc import Callable
    from pathlib import Path

    from pickeval.lake import Lake
    from pickeval.reeval.outcome import ReevalResult

__all__ = ["WatchLog", "utc_stamp", "watch"]


def utc_stamp(moment: datetime | None = None) -> str:
    """``2026-12-22T01:02:03Z``: the time in UTC, to the second."""
    return (moment or datetime.now(UTC)).astimezone(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


class WatchLog:
    """The lines of a run of passes. ``checkpoint`` (a pass's ``log``) hears a checkpoint as it is
    done; :meth:`finished` adds the checkpoints whose state changed since the last pass (all of them
    after the first), those gone from the tree, and the pass's status line."""

    def __init__(self, echo: Callable[[str], Any], *, clock: Callable[[], datetime] | None = None) -> None:
        self._echo = echo
        self._clock = clock or (lambda: datetime.now(UTC))
        self._states: dict[str, tuple[str, tuple[str, ...]]] | None = None
        self._warnings: tuple[str, ...] = ()
        self.passes = 0

    def say(self, text: str) -> None:
        self._echo(f"{utc_stamp(self._clock())} {text}")

    def checkpoint(self, line: str) -> None:
        self.say(line)

    def finished(self, result: ReevalResult) -> None:
        self.passes += 1
        states = {o.record.checkpoint_id: (o.status, o.where) for o in result.outcomes}
        before = self._states
        for outcome in result.outcomes:
            if outcome.new:
                continue  # heard as it was done
            if (
                before is None
                or before.get(outcome.record.checkpoint_id) != states[outcome.record.checkpoint_id]
            ):
                self.say(outcome.line())
        for gone, (_, where) in (before or {}).items():
            if gone not in states:
                self.say(
                    f"gone        {gone[:12]} ({', '.join(where)}): no longer under the checkpoints folder"
                )
        self._states = states
        if result.rebuilt:
            for path in result.leaderboard:
                self.say(f"leaderboard: {path}")
        if result.warnings != self._warnings:
            for warning in result.warnings:
                self.say(f"warning: {warning}")
            self._warnings = result.warnings
        self.say(f"pass {self.passes}: {result.summary()}")

    def skipped(self, error: Exception) -> None:
        """A pass that ended in ``error``: one line (a pickeval refusal as it reads, anything else with
        its type), and the watch goes on."""
        self.passes += 1
        text = str(error) if isinstance(error, PickevalError) else f"{type(error).__name__}: {error}"
        self.say(f"pass {self.passes} skipped: {' '.join(text.split())}")


def watch(
    lake: Lake | Path | str,
    checkpoints: Path | str,
    *,
    interval_s: float,
    passes: int | None = None,
    on_pass: Callable[[ReevalResult], None] | None = None,
    on_error: Callable[[Exception], None] | None = None,
    **options: Any,
) -> None:
    """Run `reevaluate` every ``interval_s`` seconds (finite, positive), ``passes`` times or until
    interrupted (SIGTERM or SIGINT: :class:`~pickeval.reeval.interrupts.PassInterrupted`, between
    passes or between two checkpoints of one). A pass that ends in any error (a lock held, a damaged
    lake, a split not made yet, a bug) is skipped, ``on_error`` hears it and the next one runs: an
    unattended watch never ends on one bad pass. ``on_pass`` hears every finished pass."""
    if not math.isfinite(interval_s) or interval_s <= 0:
        msg = f"--interval {interval_s!r}: give a finite positive number of seconds, such as 600"
        raise ConfigError(msg)
    done = 0
    with stoppable():
        try:
            while passes is None or done < passes:
                started = time.monotonic()
                try:
                    result = reevaluate(lake, checkpoints, **options)
                except Exception as err:  # one bad pass never ends a watch; interrupts (BaseException) do
                    done += 1
                    if on_error is not None:
                        on_error(err)
                else:
                    done += 1
                    if on_pass is not None:
                        on_pass(result)
                if passes is not None and done >= passes:
                    return
                time.sleep(max(0.0, interval_s - (time.monotonic() - started)))
        except PassInterrupted as err:
            if err.told:
                raise
            msg = f"{err.signal_name}: stopped after {done} complete passes; nothing was being written"
            raise PassInterrupted(err.signum, msg) from None
