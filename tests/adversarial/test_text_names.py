"""Threat: a model, checkpoint, plan or variant name that is markup: ``$\\undefinedcmd$`` (mathtext
that matplotlib cannot parse), ``<script>`` / ``onerror`` (HTML that Markdown passes through), ``|``
(a new table column), a backtick (code), a newline (a second line of a log or a table).

Guaranteed: names are text. Every figure draws the name's characters (no mathtext, no LaTeX); the
HTML page escapes them; the Markdown report, the leaderboard's Markdown and the ablation table show
them as characters, on one line, in their own column; a progress or reeval line stays one line.
"""

from __future__ import annotations

import io
import re
from dataclasses import replace
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import duckdb
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.cli.progress_lines import LineProgress, echo_line
from pickeval.config.plain_text import markdown_text, one_line
from pickeval.evaluate.ablate import AblationPlan, AblationResult, Variant
from pickeval.models.deep.config import DeepConfig
from pickeval.reports import RunRows, report_from_rows, write_report
from pickeval.reports.figures import leaderboard_figure
from pickeval.reports.html import render_html
from pickeval.reports.markdown import _fence, render_markdown
from pickeval.sql import render
from tests.reports._synthetic import BETTER, WORSE, synthetic_run, synthetic_table

if TYPE_CHECKING:
    from pathlib import Path

    import pytest

    from pickeval.reports.cards import ModelCard

MATH = "$\\undefinedcmd$"
HTML = '<script>alert(1)</script><img src=x onerror="alert(2)">'
PIPES = "left | right"
TICKS = "`code` & more"
NEWLINE = "first\nsecond"


def _renamed(names: dict[str, str]) -> tuple[RunRows, list[ModelCard], Any]:
    """The synthetic run with its models renamed, in the stored rows and in the cards."""
    _, cards, scores = synthetic_run(n_replicates=20)
    table = synthetic_table(n_replicates=20)
    column = table.column("model_name")
    for mid, name in names.items():
        column = pc.if_else(pc.equal(table.column("model_id"), mid), pa.scalar(name), column)
    table = table.set_column(table.schema.get_field_index("model_name"), "model_name", column)
    cards = [replace(c, name=names.get(c.model_id, c.name)) for c in cards]
    return RunRows(table), cards, scores


def test_a_mathtext_name_is_drawn_as_its_characters_in_the_leaderboard_figure() -> None:
    figure = leaderboard_figure(
        [(f"{MATH} 0123abcd", 0.8, 0.7, 0.9, 0.75, True), ("a$x$b", 0.7, 0.6, 0.8, 0.7, False)]
    )
    assert figure is not None
    assert b"$\\undefinedcmd$ 0123abcd" in figure.svg and b"a$x$b" in figure.svg
    assert figure.png().startswith(b"\x89PNG")


def test_a_report_of_a_mathtext_name_draws_every_figure(tmp_path: Path) -> None:
    rows, cards, scores = _renamed({BETTER: MATH, WORSE: "cost $5 or $6"})
    report = report_from_rows(rows, cards, scores=scores)
    assert report.figures
    drawn = [f for f in report.figures if MATH.encode() in f.svg]
    assert len(drawn) >= 3  # ROC, PR, calibration, histograms, ... each name the model
    assert any(b"cost $5 or $6" in f.svg for f in report.figures)
    written = write_report(report, tmp_path / "report.md", figures=tmp_path / "figures")
    assert all(p.stat().st_size > 0 for p in written)
    assert MATH.replace("\\", "\\\\") in (tmp_path / "report.md").read_text()


def _markdown_rows(text: str, header: str) -> list[list[str]]:
    """The rows of the Markdown table whose header row starts with ``header``, split on unescaped |."""
    lines = text.splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith(f"| {header}"))
    rows = []
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]])
    return rows


def test_markdown_shows_hostile_names_as_characters_in_their_column() -> None:
    rows, cards, scores = _renamed({BETTER: HTML, WORSE: f"{PIPES} {TICKS} {NEWLINE}"})
    report = report_from_rows(rows, cards, scores=scores)
    text = render_markdown(report)
    assert "<script" not in text and "<img" not in text  # onerror="..." is then mere text
    assert '&lt;script>alert(1)&lt;/script>&lt;img src=x onerror="alert(2)">' in text
    assert "left \\| right \\`code\\` & more first second" in text
    assert "first\nsecond" not in text
    table = _markdown_rows(text, "model")
    assert len({len(r) for r in table}) == 1  # no name added a column
    # and the HTML page still escapes them
    page = render_html(report)
    assert "<script>alert" not in page and "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert 'onerror="alert' not in page


def test_markdown_text_escapes_each_character_once() -> None:
    # what opens HTML is escaped; what cannot is left as a reader expects it in a terminal
    assert markdown_text("p < 0.01 & q > 0.2") == "p < 0.01 & q > 0.2"
    tags = "&amp;copy; &amp;#65; &lt;b> &lt;/i> &lt;!-- &lt;?x"
    assert markdown_text("&copy; &#65; <b> </i> <!-- <?x") == tags
    assert markdown_text("> quoted") == "\\> quoted"
    assert markdown_text("&amp;") == "&amp;amp;"  # an entity in a name shows as its characters
    assert markdown_text("a\\|b") == "a\\\\\\|b"  # a backslash, then a pipe: both shown
    assert markdown_text("[x](javascript:1)") == "\\[x\\](javascript:1)"
    assert markdown_text("x\r\n\x1b\u2028y") == "x    y"
    assert _fence("a ``` b ```` c") == "`````"


class _Run:
    """The few members of an evaluation run the ablation table reads."""

    n, n_failure, split, run_id = 40, 6, "blocks", "run-1"

    def metric(self, mid: str, metric: str, **_: object) -> Any:
        value = {"auc": 0.81, "delong_p": 0.2}.get(metric, 0.8)
        return type("M", (), {"value": value, "low": 0.7, "high": 0.9})()


def test_the_ablation_table_keeps_a_pipe_in_a_variant_name_in_its_column(tmp_path: Path) -> None:
    config = DeepConfig()
    variants = (Variant("default", "base", config), Variant(f"{PIPES}\n<b>x</b>", "a|b", config))
    plan = AblationPlan("plan `x`", "blocks", "default", variants)
    result = AblationResult(
        plan,
        _Run(),  # type: ignore[arg-type]
        checkpoints={},
        model_ids={"default": "m0", variants[1].name: "m1"},
        table_path=tmp_path / "ablations.md",
    )
    text = result.markdown()
    table = _markdown_rows(text, "axis")
    assert [len(r) for r in table] == [6] * 5
    assert table[3][:2] == ["a\\|b", "left \\| right &lt;b>x&lt;/b>"]
    assert "plan \\`x\\`" in text and "<b>" not in text


def test_a_newline_in_a_name_never_splits_a_progress_line(capsys: pytest.CaptureFixture[str]) -> None:
    stream = io.StringIO()
    lines = LineProgress(stream, now=lambda: datetime(2026, 12, 22, tzinfo=UTC))
    bar = lines.child(f"evaluate {NEWLINE}\x1b[2J")
    bar.start(2)
    bar.finish("ok")
    written = stream.getvalue().splitlines()
    assert len(written) == 2
    assert written[0] == "2026-12-22T00:00:00Z evaluate first\\nsecond\\x1b[2J: started, 0/2"
    echo_line(f"failed      {NEWLINE} 0123: bad\r\n")
    assert capsys.readouterr().out == "failed      first\\nsecond 0123: bad\\r\\n\n"
    assert one_line("plain é") == "plain é"


def test_sql_markdown_cells_are_text() -> None:
    query = (
        "SELECT '<img src=x onerror=alert(1)>' AS model_name, 'a|b' AS \"x|y\", "
        "'one' || chr(10) || '`two`' AS n"
    )
    result = duckdb.sql(query)
    assert result is not None
    text = render(result, fmt="markdown").text
    assert text.splitlines() == [
        "| model_name | x\\|y | n |",
        "|---|---|---|",
        "| &lt;img src=x onerror=alert(1)> | a\\|b | one \\`two\\` |",
    ]
