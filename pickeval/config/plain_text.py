"""Names as plain text wherever pickeval writes them: a Markdown cell, one log line.

Model, variant, plan and checkpoint names come from files anyone can write. A name is text, never
markup: in Markdown ``<script>`` stays visible characters, ``|`` never starts a new column and a
backtick never opens code; in a log a newline never starts a second line that a reader (or a log
parser) would take for pickeval's own.
"""

from __future__ import annotations

import re
import unicodedata

__all__ = ["markdown_text", "one_line"]

# Each character is replaced once (no escape is escaped again). A backslash for those that open
# Markdown syntax that hides or changes text: code spans, table columns, links, emphasis (``_`` only at
# a word's edge: inside a word, as in ``p_success``, it cannot open one), and a heading, list or quote
# marker first on the line. An entity for the characters that open HTML (Markdown passes raw HTML
# through), but only where they would: ``&`` before an entity's name, ``<`` before a tag's first
# character. Elsewhere they are literal, so "p < 0.01" and "Obuchowski & McClish" read as written.
_MARKDOWN = {"\\": "\\\\"}
_MARKDOWN.update({c: "\\" + c for c in "`|[]*~"})
_OPENS_SYNTAX = re.compile(
    r"&(?=#?[A-Za-z0-9]+;)|<(?=[A-Za-z/!?])"  # an entity, a tag
    r"|(?<![A-Za-z0-9])_|_(?![A-Za-z0-9])"  # emphasis at a word's edge
    r"|^\s*(?:>|#(?=#{0,5}(?:\s|$))|[-+](?=\s|$)|\d{1,9}[.)](?=\s|$))"  # a quote, heading, list item
)
_ENTITIES = {"&": "&amp;", "<": "&lt;"}
_SHORT_ESCAPES = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}


def _is_control(char: str) -> bool:
    # Cc: C0/C1 controls (newline, escape, NUL, ...); Zl/Zp: the Unicode line and paragraph
    # separators, which editors and some log viewers also break lines at.
    return unicodedata.category(char) in ("Cc", "Zl", "Zp")


def markdown_text(text: str) -> str:
    """``text`` as Markdown that renders as exactly these characters, on one line (control
    characters become spaces): for table cells, headings and paragraphs built from names."""
    opens_syntax = {m.end() - 1 for m in _OPENS_SYNTAX.finditer(text)}
    out = []
    for k, char in enumerate(text):
        if k in opens_syntax:
            out.append(_ENTITIES.get(char, "\\" + char))
        elif char in _MARKDOWN:
            out.append(_MARKDOWN[char])
        elif _is_control(char):
            out.append(" ")
        else:
            out.append(char)
    return "".join(out)


def one_line(text: str) -> str:
    """``text`` with every control character written as an escape (``\\n``, ``\\x1b``, ``\\u2028``),
    so that it is one line on a terminal and in a log whatever a name in it holds. A backslash is
    left as it is: the line is for reading, not for parsing back."""
    if text.isprintable():  # the common case: nothing to do
        return text
    out = []
    for char in text:
        if char in _SHORT_ESCAPES:
            out.append(_SHORT_ESCAPES[char])
        elif _is_control(char):
            code = ord(char)
            out.append(f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}")
        else:
            out.append(char)
    return "".join(out)
