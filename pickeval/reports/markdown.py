"""A report as Markdown (for a pull request or a terminal): the same sections and the same text
cells as the HTML page; figures as links to their PNG files when they were written."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pickeval.reports.content import Report, Section, Table

__all__ = ["render_markdown"]


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def _table(table: Table) -> list[str]:
    flagged = any(table.flags)
    columns = list(table.columns)
    lines = [f"### {table.title}", ""]
    lines.append("| " + " | ".join(_cell(c) for c in columns) + " |")
    lines.append("|" + "|".join(":--" if k == 0 else "--:" for k in range(len(columns))) + "|")
    for k, row in enumerate(table.rows):
        cells = [_cell(c) for c in row]
        if flagged and table.flag(k) in ("worse", "best"):
            cells[0] = f"**{cells[0]}**"
        lines.append("| " + " | ".join(cells) + " |")
    if table.note:
        lines += ["", f"_{table.note}_"]
    return [*lines, ""]


def _section(section: Section, figures: str | None) -> list[str]:
    lines = [f"## {section.title}", ""]
    for paragraph in section.paragraphs:
        lines += [paragraph, ""]
    for table in section.tables:
        lines += _table(table)
    for figure in section.figures:
        if figures is not None:
            lines += [f"![{figure.caption}]({figures}/{figure.name}.png)", ""]
        else:
            lines += [
                f"_Figure: {figure.caption} (in the HTML report, or `--figures DIR` for PNG files)_",
                "",
            ]
    for caption, text in section.blocks:
        lines += [f"### {caption}", "", "```toml", text, "```", ""]
    return lines


def render_markdown(report: Report, *, figures: str | None = None) -> str:
    """The report as Markdown; ``figures`` is the folder (relative to the file) of the PNG figures."""
    lines = [f"# {report.title}", "", report.subtitle, ""]
    lines += [f"- {line}" for line in report.headline]
    lines.append("")
    for section in report.sections:
        lines += _section(section, figures)
    return "\n".join(lines).rstrip() + "\n"
