"""A report as Markdown (for a pull request or a terminal): the same sections and the same text
cells as the HTML page; figures as links to their PNG files when they were written.

Every text of a report is plain text (model and checkpoint names among it), so every one is escaped
here as the HTML page escapes it: a name holding ``<script>``, ``|`` or a newline shows as those
characters and never adds markup, a column or a line.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

from pickeval.config.plain_text import markdown_text

if TYPE_CHECKING:
    from pickeval.reports.content import Report, Section, Table

__all__ = ["render_markdown"]

_BACKTICKS = re.compile(r"`+")


def _table(table: Table) -> list[str]:
    flagged = any(table.flags)
    columns = list(table.columns)
    lines = [f"### {markdown_text(table.title)}", ""]
    lines.append("| " + " | ".join(markdown_text(c) for c in columns) + " |")
    lines.append("|" + "|".join(":--" if k == 0 else "--:" for k in range(len(columns))) + "|")
    for k, row in enumerate(table.rows):
        cells = [markdown_text(c) for c in row]
        if flagged and table.flag(k) in ("worse", "best"):
            cells[0] = f"**{cells[0]}**"
        lines.append("| " + " | ".join(cells) + " |")
    if table.note:
        lines += ["", f"_{markdown_text(table.note)}_"]
    return [*lines, ""]


def _fence(text: str) -> str:
    """A code fence longer than any run of backticks in ``text``, so the block cannot be closed early."""
    longest = max((len(run) for run in _BACKTICKS.findall(text)), default=0)
    return "`" * max(3, longest + 1)


def _section(section: Section, figures: str | None) -> list[str]:
    lines = [f"## {markdown_text(section.title)}", ""]
    for paragraph in section.paragraphs:
        lines += [markdown_text(paragraph), ""]
    for table in section.tables:
        lines += _table(table)
    for figure in section.figures:
        caption = markdown_text(figure.caption)
        if figures is not None:
            lines += [f"![{caption}]({figures}/{figure.name}.png)", ""]
        else:
            lines += [f"_Figure: {caption} (in the HTML report, or `--figures DIR` for PNG files)_", ""]
    for caption, text in section.blocks:
        fence = _fence(text)
        lines += [f"### {markdown_text(caption)}", "", f"{fence}toml", text, fence, ""]
    return lines


def render_markdown(report: Report, *, figures: str | None = None) -> str:
    """The report as Markdown; ``figures`` is the folder (relative to the file) of the PNG figures."""
    lines = [f"# {markdown_text(report.title)}", "", markdown_text(report.subtitle), ""]
    lines += [f"- {markdown_text(line)}" for line in report.headline]
    lines.append("")
    for section in report.sections:
        lines += _section(section, figures)
    return "\n".join(lines).rstrip() + "\n"
