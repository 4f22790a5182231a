"""Numbers as a report prints them: one formatting for every renderer."""

from __future__ import annotations

import math

__all__ = ["count", "interval", "num", "p_value", "percent", "signed", "span"]

DASH = "–"


def _finite(value: float | None) -> bool:
    return value is not None and math.isfinite(value)


def num(value: float | None, digits: int = 3) -> str:
    return f"{value:.{digits}f}" if _finite(value) else "n/a"


def signed(value: float | None, digits: int = 3) -> str:
    return f"{value:+.{digits}f}" if _finite(value) else "n/a"


def percent(value: float | None, digits: int = 1, *, sign: bool = False) -> str:
    if not _finite(value):
        return "n/a"
    assert value is not None
    return f"{value * 100:{'+' if sign else ''}.{digits}f}%"


def interval(low: float | None, high: float | None, *, style: str = "num", digits: int = 3) -> str:
    """``low–high`` in the style of its estimate (``num``, ``signed`` or ``percent``)."""
    if not (_finite(low) and _finite(high)):
        return "n/a"
    if style == "percent":
        return f"{percent(low, digits - 2, sign=True)}{DASH}{percent(high, digits - 2, sign=True)}"
    if style == "rate":
        return f"{percent(low, digits - 2)}{DASH}{percent(high, digits - 2)}"
    fmt = signed if style == "signed" else num
    return f"{fmt(low, digits)}{DASH}{fmt(high, digits)}"


def span(low: str, high: str) -> str:
    """An interval of two formatted bounds in words: "-40% to -6%" reads where "-40%–-6%" does not;
    every signed interval of a sentence (the headline, the verdicts) is written this way."""
    return "n/a" if "n/a" in (low, high) else f"{low} to {high}"


def p_value(value: float | None) -> str:
    if not _finite(value):
        return "n/a"
    assert value is not None
    return "<1e-16" if value < 1e-16 else f"{value:.2g}"


def count(value: float | None) -> str:
    return str(round(value)) if value is not None and _finite(value) else "n/a"
