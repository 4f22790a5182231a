"""What a report holds, independent of how it is drawn: sections of tables, figures and text.

The HTML and Markdown renderers walk the same `Report`, and every number in it is already text
(formatted once, in `pickeval.reports.numbers`), so the two formats cannot disagree on a figure.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = ["Figure", "Report", "Section", "Table"]


@dataclass(frozen=True)
class Table:
    """A table of text cells; ``flags`` marks rows (``worse``, ``small``, ``best``, or '')."""

    title: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    note: str = ""
    flags: tuple[str, ...] = ()
    numeric: bool = True  # False: a table of facts (text), left-aligned

    def __post_init__(self) -> None:
        if any(len(row) != len(self.columns) for row in self.rows):
            msg = f"table {self.title!r}: every row needs {len(self.columns)} cells"
            raise ValueError(msg)
        if self.flags and len(self.flags) != len(self.rows):
            msg = f"table {self.title!r}: one flag per row, or none"
            raise ValueError(msg)

    def flag(self, index: int) -> str:
        return self.flags[index] if self.flags else ""


@dataclass(frozen=True)
class Figure:
    """One figure: SVG for the HTML page, and PNG for slides (``--figures``), drawn only when asked."""

    name: str  # the file stem of its PNG
    caption: str
    svg: bytes
    draw_png: Callable[[], bytes] = field(compare=False, repr=False)

    def png(self) -> bytes:
        return self.draw_png()


@dataclass(frozen=True)
class Section:
    title: str
    paragraphs: tuple[str, ...] = ()
    tables: tuple[Table, ...] = ()
    figures: tuple[Figure, ...] = ()
    blocks: tuple[tuple[str, str], ...] = ()  # (caption, preformatted text), e.g. a model's config


@dataclass(frozen=True)
class Report:
    title: str
    subtitle: str
    sections: tuple[Section, ...]
    headline: tuple[str, ...] = ()  # the few lines a terminal prints

    @property
    def figures(self) -> tuple[Figure, ...]:
        return tuple(f for s in self.sections for f in s.figures)
