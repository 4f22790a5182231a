"""Paths and messages are printed literally: rich markup in them is text, not style.

Before, a log at ``logs/a[/]b.bag`` made the ingest's progress bar raise ``MarkupError`` (the whole
ingest died on a file name) and ``logs/[red]x.bag`` was printed as ``logs/x.bag``.
"""

from __future__ import annotations

import io
from collections import Counter
from typing import TYPE_CHECKING

import pytest
from rich.console import Console

from pickeval.cli.console import RichProgress, print_cell_summaries, print_ingest_report
from pickeval.ingest.pipeline import IngestOptions, IngestReport, ingest
from pickeval.ingest.results import SourceResult
from pickeval.sim.fleet import CellSummary
from tests.support.cell_logs import any_size_map, write_cell_log

if TYPE_CHECKING:
    from pathlib import Path

HOSTILE = ("a[/]b", "[red]x", "[bold]y[/bold]", "c[link=file:///etc]d")


def _console(*, terminal: bool = True) -> Console:
    """A recording console; ``terminal`` draws rich bars, otherwise progress is timestamped lines."""
    return Console(file=io.StringIO(), record=True, width=250, color_system=None, force_terminal=terminal)


def _drawn(console: Console) -> str:
    """What a person sees: the recorded rich output on a terminal, the plain lines off one."""
    file = console.file
    assert isinstance(file, io.StringIO)
    return console.export_text() if console.is_terminal else file.getvalue()


@pytest.mark.parametrize("terminal", [True, False], ids=["bars", "lines"])
@pytest.mark.parametrize("name", HOSTILE)
def test_a_bar_shows_its_name_and_outcome_literally(name: str, terminal: bool) -> None:
    console = _console(terminal=terminal)
    with RichProgress(console) as progress:
        progress.start(1, f"top {name}")
        bar = progress.child(f"/logs/{name}.bag")
        bar.start(10)
        bar.advance(10, f"detail {name}")
        bar.finish("failed")
        progress.advance(1, name)
    text = _drawn(console)
    assert f"top {name}" in text
    drawn_outcome = f"/logs/{name}.bag failed" if terminal else f"/logs/{name}.bag: finished 10/10 failed"
    assert drawn_outcome in text


@pytest.mark.parametrize("name", HOSTILE)
def test_the_ingest_report_prints_paths_and_messages_literally(name: str) -> None:
    report = IngestReport(
        [
            SourceResult(0, f"/logs/{name}.bag", "failed", f"/logs/{name}.bag: empty file"),
            SourceResult(1, f"/logs/{name}-2.bag", "partial", f"lost {name}"),
        ]
    )
    console = _console()
    print_ingest_report(report, console)
    text = console.export_text()
    assert f"failed /logs/{name}.bag: empty file" in text
    assert f"partial /logs/{name}-2.bag: lost {name}" in text


def test_cell_ids_and_titles_are_printed_literally() -> None:
    console = _console()
    summary = CellSummary("cell-[red]1", "standard", "items", scenes=2, outcomes=Counter(success=2))
    print_cell_summaries([summary], "into /out/[/]here", console)
    text = console.export_text()
    assert "cell-[red]1" in text and "into /out/[/]here" in text


def test_an_ingest_of_a_log_named_like_markup_draws_its_bar(tmp_path: Path) -> None:
    logs = tmp_path / "logs[/]" / "[red]cell"
    write_cell_log(logs / "a[/]b", scenes=2)
    console = _console()
    with RichProgress(console) as progress:
        report = ingest(
            [tmp_path], tmp_path / "lake", options=IngestOptions(topic_map=any_size_map()), progress=progress
        )
    assert [r.status for r in report.results] == ["ok"]
    assert "logs[/]/[red]cell/a[/]b ok" in _drawn(console)
