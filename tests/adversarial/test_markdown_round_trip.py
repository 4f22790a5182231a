"""`markdown_text` renders, through a CommonMark renderer with GFM tables, as exactly its input.

markdown-it-py is rich's Markdown parser (a dependency already), so these tests need nothing more.
"""

from __future__ import annotations

import html
import re

import numpy as np
import pytest
from markdown_it import MarkdownIt

from pickeval.config.plain_text import markdown_text

_RENDERER = MarkdownIt("commonmark").enable(["table", "strikethrough"])
_PARAGRAPH = re.compile(r"^<p>(.*)</p>\n$", re.DOTALL)

HOSTILE = [
    "Obuchowski & McClish",
    "p < 0.01 and q > 0.2",
    '<script>alert(1)</script><img src=x onerror="alert(2)">',
    "&copy; &#65; &amp;",
    "> quoted",
    "# heading",
    "1. a list",
    "12) another",
    "- item",
    "+ item",
    "[x](javascript:alert(1))",
    "`code` and ``more``",
    "*em* **strong** _u_ __b__ ~~gone~~",
    "sim_truth.p_success stays as written",
    "a\\|b and a \\ at the end \\",
    "<!-- hidden --> <?pi?> <http://example.com>",
]


def _rendered_text(markdown: str) -> str:
    out = _RENDERER.render(markdown)
    match = _PARAGRAPH.match(out)
    assert match is not None, f"{markdown!r} rendered as more than one paragraph: {out!r}"
    assert "<" not in match.group(1), f"{markdown!r} rendered markup: {out!r}"
    return html.unescape(match.group(1))


@pytest.mark.parametrize("text", HOSTILE)
def test_a_paragraph_renders_as_its_characters(text: str) -> None:
    assert _rendered_text(markdown_text(text)) == text


def test_random_strings_of_markdown_characters_render_as_themselves() -> None:
    alphabet = list("ab1 _*~`|[]()<>&#;!?/\\-+.=")
    rng = np.random.default_rng(7)
    for _ in range(2_000):
        text = "".join(rng.choice(alphabet, size=int(rng.integers(1, 12))))
        if text != text.strip():
            continue  # a paragraph's edges are trimmed by every renderer: not a name's concern
        assert _rendered_text(markdown_text(text)) == text, repr(text)


def test_a_table_cell_keeps_its_column_and_characters() -> None:
    cells = ["a|b", "<b>x</b> & y", "_under_ p_value", "`tick`"]
    row = "| " + " | ".join(markdown_text(c) for c in cells) + " |"
    table = "| " + " | ".join(f"c{k}" for k in range(len(cells))) + " |\n|" + "--|" * len(cells) + "\n" + row
    body = _RENDERER.render(table)
    found = [html.unescape(c) for c in re.findall(r"<td>(.*?)</td>", body)]
    assert found == cells


@pytest.mark.parametrize(
    "number", ["0.846", "+0.342–+0.630", "-0.012", "3.4e-13", "1,200", "12.5%", "p < 0.01"]
)
def test_numbers_are_written_as_they_are(number: str) -> None:
    # a report's numbers are compared across its Markdown and HTML forms: never an escape inside one
    assert markdown_text(number) == number
