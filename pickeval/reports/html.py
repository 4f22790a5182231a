"""A report as one self-contained HTML file: inline CSS, figures as SVG data URIs, no script, no
network; readable on a laptop and printable (figures and tables are kept whole across pages)."""

from __future__ import annotations

import base64
import re
from html import escape
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pickeval.reports.content import Figure, Report, Section, Table

__all__ = ["render_html"]

_CSS = """
:root { color-scheme: light; }
body { font: 14px/1.45 system-ui, -apple-system, "Segoe UI", sans-serif; color: #1a1a1a;
  max-width: 1100px; margin: 2rem auto; padding: 0 1rem; }
h1 { font-size: 1.6rem; margin-bottom: .2rem; }
h2 { font-size: 1.25rem; border-bottom: 1px solid #ccc; padding-bottom: .2rem; margin-top: 2rem; }
h3 { font-size: 1rem; margin: 1.2rem 0 .4rem; }
p.subtitle { color: #555; margin-top: 0; }
ul.headline { background: #f4f6f8; padding: .6rem 1.6rem; border-radius: 4px; }
nav ol { columns: 2; font-size: .9rem; }
table { border-collapse: collapse; margin: .4rem 0 .2rem; font-size: .85rem;
  font-variant-numeric: tabular-nums; }
th, td { border: 1px solid #d0d0d0; padding: .2rem .45rem; text-align: right; }
th { background: #f0f0f0; }
td:first-child, th:first-child { text-align: left; }
table.facts td, table.facts th { text-align: left; }
tr.worse td { background: #fdecea; }
tr.small td { color: #888; font-style: italic; }
tr.best td { background: #e8f5e9; font-weight: 600; }
tr.failed td { background: #fff4e5; }
p.note { color: #555; font-size: .8rem; margin-top: .1rem; }
.scroll { overflow-x: auto; }
figure { margin: 1rem 0; display: inline-block; vertical-align: top; max-width: 100%; }
figure img { max-width: 100%; height: auto; }
figcaption { font-size: .8rem; color: #444; width: 0; min-width: 100%; }
pre { background: #f7f7f7; padding: .6rem; font-size: .8rem; overflow-x: auto; }
@media print {
  body { margin: 0; max-width: none; font-size: 11px; }
  nav { display: none; }
  table, figure, pre { page-break-inside: avoid; break-inside: avoid; }
  h2 { page-break-after: avoid; break-after: avoid; }
  .scroll { overflow: visible; }
  pre { white-space: pre-wrap; overflow-wrap: anywhere; }  /* a config line is wrapped, never cut */
}
"""


def _anchor(title: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")


def _table(table: Table) -> str:
    head = "".join(f"<th>{escape(c)}</th>" for c in table.columns)
    body = []
    for k, row in enumerate(table.rows):
        flag = table.flag(k)
        attr = f' class="{escape(flag)}"' if flag else ""
        body.append(f"<tr{attr}>" + "".join(f"<td>{escape(cell)}</td>" for cell in row) + "</tr>")
    note = f'<p class="note">{escape(table.note)}</p>' if table.note else ""
    kind = "" if table.numeric else ' class="facts"'
    return (
        f'<h3>{escape(table.title)}</h3>\n<div class="scroll"><table{kind}><thead><tr>{head}</tr></thead>'
        f"<tbody>{''.join(body)}</tbody></table></div>{note}"
    )


def _figure(figure: Figure) -> str:
    data = base64.b64encode(figure.svg).decode("ascii")
    return (
        f'<figure id="figure-{escape(figure.name)}"><img src="data:image/svg+xml;base64,{data}" '
        f'alt="{escape(figure.caption)}"><figcaption>{escape(figure.caption)}</figcaption></figure>'
    )


def _section(section: Section) -> str:
    parts = [f'<section id="{_anchor(section.title)}"><h2>{escape(section.title)}</h2>']
    parts += [f"<p>{escape(p)}</p>" for p in section.paragraphs]
    parts += [_table(t) for t in section.tables]
    parts += [_figure(f) for f in section.figures]
    parts += [f"<h3>{escape(caption)}</h3><pre>{escape(text)}</pre>" for caption, text in section.blocks]
    parts.append("</section>")
    return "\n".join(parts)


def render_html(report: Report) -> str:
    """The whole page as text."""
    toc = "".join(f'<li><a href="#{_anchor(s.title)}">{escape(s.title)}</a></li>' for s in report.sections)
    headline = "".join(f"<li>{escape(line)}</li>" for line in report.headline)
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        f"<title>{escape(report.title)}</title><style>{_CSS}</style></head><body>\n"
        f'<h1>{escape(report.title)}</h1><p class="subtitle">{escape(report.subtitle)}</p>\n'
        + (f'<ul class="headline">{headline}</ul>\n' if headline else "")
        + f"<nav><ol>{toc}</ol></nav>\n"
        + "\n".join(_section(s) for s in report.sections)
        + "\n</body></html>\n"
    )
