"""The terminal side of ``pickeval ingest``: a rich progress bar per source and a closing summary."""

from __future__ import annotations

from collections import Counter
from typing import TYPE_CHECKING

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from pickeval.ingest.pipeline import SKIPPED, IngestReport, SourceResult, SourceTask
from pickeval.ingest.pipeline import Progress as IngestProgress
from pickeval.lake.manifest import FAILED

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rich.console import Console

_STYLE = {"ok": "green", "partial": "yellow", FAILED: "red", SKIPPED: "dim"}


class RichProgress(IngestProgress):
    """One bar per source: messages read of messages expected, then its status."""

    def __init__(self, console: Console) -> None:
        self.console = console
        self.bars = Progress(
            TextColumn("{task.description}", markup=True),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            transient=False,
        )
        self._ids: dict[int, int] = {}

    def start(self, sources: Sequence[SourceTask]) -> None:
        self.bars.start()
        for task in sources:
            self._ids[task.index] = int(self.bars.add_task(_short(task.name), total=None))

    def advance(self, index: int, done: int, total: int) -> None:
        self.bars.update(self._ids[index], completed=done, total=total)  # type: ignore[arg-type]

    def finish(self, result: SourceResult) -> None:
        bar = self._ids[result.index]
        style = _STYLE.get(result.status, "white")
        self.bars.update(bar, description=f"[{style}]{_short(result.name)} {result.status}[/]")  # type: ignore[arg-type]
        task = self.bars.tasks[self._ids[result.index]]
        self.bars.update(bar, total=task.total or 1, completed=task.total or 1)  # type: ignore[arg-type]

    def stop(self) -> None:
        self.bars.stop()


def _short(name: str, width: int = 48) -> str:
    return name if len(name) <= width else "…" + name[-(width - 1) :]


def print_report(report: IngestReport, console: Console) -> None:
    """One line per source that failed or read with losses, then the totals."""
    for result in report.results:
        if result.status == FAILED:
            console.print(f"[red]failed[/] {result.message}", markup=True, highlight=False, soft_wrap=True)
        elif result.status == "partial":
            console.print(
                f"[yellow]partial[/] {result.name}: {result.message}",
                markup=True,
                highlight=False,
                soft_wrap=True,
            )
    statuses = Counter(r.status for r in report.results)
    rows: Counter[str] = Counter()
    for result in report.results:
        if result.status not in (FAILED, SKIPPED):
            rows.update(result.counts.get("rows", {}))
    console.print(
        f"{len(report.results)} sources: {statuses['ok'] + statuses['partial']} ingested "
        f"({statuses['partial']} with losses), {statuses[SKIPPED]} already in the lake, "
        f"{statuses[FAILED]} failed; "
        f"{rows['scenes']} scenes, {rows['picks']} picks, {rows['quarantine']} rows quarantined",
        highlight=False,
        soft_wrap=True,
    )
