"""The terminal: rich progress bars behind :class:`pickeval.engine.Progress`, and the closing reports.

The only module besides the CLI that imports rich. Whatever comes from data (log paths, cell ids,
error messages) is drawn as :class:`rich.text.Text`, never parsed as markup: a path holding ``[/]``
would otherwise raise ``MarkupError`` and one holding ``[red]`` would lose those characters.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, ProgressColumn, TimeElapsedColumn
from rich.progress import Progress as RichBars
from rich.table import Column, Table
from rich.text import Text

from pickeval.cli.progress_lines import LineProgress
from pickeval.config.plain_text import one_line

if TYPE_CHECKING:
    from types import TracebackType

    from rich.progress import Task, TaskID

    from pickeval.engine import Progress
    from pickeval.ingest.pipeline import IngestReport
    from pickeval.logs.inspect import LogReport
    from pickeval.sim.fleet import CellSummary

# Styles of the outcomes a bar finishes with; any other outcome is drawn plain.
OUTCOME_STYLES = {"ok": "green", "partial": "yellow", "failed": "red", "skipped": "dim"}
LABEL_WIDTH = 48


class _Label(ProgressColumn):
    """The bar's description and its latest detail, literally (see the module docstring); on one
    line, so a bar never spreads over two."""

    def __init__(self) -> None:
        super().__init__(table_column=Column(no_wrap=True))

    def render(self, task: Task) -> Text:
        detail = str(task.fields.get("detail", ""))
        label = Text(short(task.description))
        if detail:
            label.append(" ")
            label.append(detail, style=OUTCOME_STYLES.get(detail, ""))
        return label


def short(name: str, width: int = LABEL_WIDTH) -> str:
    """``name`` on one line (control characters escaped), its start cut to fit ``width`` (the end of
    a path says most)."""
    name = one_line(name)
    return name if len(name) <= width else "…" + name[-(width - 1) :]


class RichProgress:
    """Bars on a rich console; this object is the top bar and :meth:`child` adds bars below it.

    The display starts at the first bar that starts (so nothing is drawn for work that never
    begins) and ends with :meth:`stop` or the ``with`` block. ``transient`` bars vanish at the end.
    On a console that is not a terminal (a log file, journald, a pipe), where bars would show nothing
    until the end, every bar writes timestamped lines instead (:class:`LineProgress`).
    """

    def __init__(self, console: Console | None = None, *, transient: bool = False) -> None:
        console = console or Console(stderr=True)
        self.bars = RichBars(
            _Label(),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=console,
            transient=transient,
        )
        self.lines = None if console.is_terminal else LineProgress(console.file)
        self._top: Progress = self.lines or _Bar(self)
        self._running = False

    def _task(self, description: str) -> TaskID:
        self._ensure_started()
        return self.bars.add_task(description, total=None, detail="")

    def _ensure_started(self) -> None:
        if not self._running:
            self.bars.start()
            self._running = True

    def start(self, total: int | None, description: str = "") -> None:
        self._top.start(total, description)

    def advance(self, n: int = 1, detail: str = "") -> None:
        self._top.advance(n, detail)

    def finish(self, detail: str = "") -> None:
        self._top.finish(detail)

    def child(self, description: str) -> Progress:
        if self.lines is not None:
            return self.lines.child(description)
        bar = _Bar(self)
        bar.task = self._task(description)
        return bar

    def stop(self) -> None:
        if self._running:
            self.bars.stop()
            self._running = False

    def __enter__(self) -> RichProgress:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()


class _Bar:
    """One bar of a :class:`RichProgress`."""

    def __init__(self, owner: RichProgress) -> None:
        self.owner = owner
        self.task: TaskID | None = None

    def _id(self, description: str = "") -> TaskID:
        if self.task is None:
            self.task = self.owner._task(description)
        return self.task

    def start(self, total: int | None, description: str = "") -> None:
        task = self._id(description)
        fields: dict[str, object] = {"description": description} if description else {}
        self.owner.bars.reset(task, total=total, **fields)  # type: ignore[arg-type]

    def advance(self, n: int = 1, detail: str = "") -> None:
        task = self._id()
        if detail:
            self.owner.bars.update(task, advance=n, detail=detail)
        else:
            self.owner.bars.advance(task, n)

    def finish(self, detail: str = "") -> None:
        task = self._id()
        state = self.owner.bars.tasks[task]  # the bar ends full, whatever was counted
        done = state.total if state.total is not None else max(state.completed, 1)
        self.owner.bars.update(task, total=done, completed=done, detail=detail)

    def child(self, description: str) -> Progress:
        return self.owner.child(description)


# --- reports ----------------------------------------------------------------------------------------
def print_ingest_report(report: IngestReport, console: Console) -> None:
    """One line per source that failed, read with losses or was held back, then the totals."""
    for result in report.results:
        if result.status == "failed":
            line = Text.assemble(("failed", "red"), " ", result.message)
        elif result.status == "partial":
            line = Text.assemble(("partial", "yellow"), " ", f"{result.name}: {result.message}")
        elif result.status == "held":
            line = Text.assemble(("held", "yellow"), " ", f"{result.name}: {result.message}")
        else:
            continue
        console.print(line, highlight=False, soft_wrap=True)
    console.print(report.summary(), highlight=False, markup=False, soft_wrap=True)


def print_cell_summaries(summaries: list[CellSummary], title: str, console: Console | None = None) -> None:
    """One column per cell and one row per outcome code: fleets are few cells, codes are many."""
    from pickeval.schemas.outcomes import OUTCOME_NAMES

    table = Table(title=Text(title))
    table.add_column("outcome")
    for s in summaries:
        table.add_column(Text(f"{s.cell_id}\n({s.policy})"), justify="right")
    table.add_row("scenes", *(str(s.scenes) for s in summaries))
    for code in OUTCOME_NAMES:
        table.add_row(code, *(str(s.outcomes.get(code, 0)) for s in summaries))
    table.add_row(
        "success:failure", *(f"{s.successes / s.failures:.1f}:1" if s.failures else "-" for s in summaries)
    )
    table.add_row("days spanned", *(f"{(s.last_ns - s.first_ns) / 86_400e9:.2f}" for s in summaries))
    (console or Console()).print(table)


_AGREES = {True: Text("yes", style="green"), False: Text("NO", style="red"), None: Text("-", style="dim")}


def print_log_reports(reports: list[LogReport], console: Console) -> None:
    """``pickeval inspect``: a table per log, then what could not be decoded or read."""
    for report in reports:
        duration = f"{report.duration_s:.3f} s" if report.duration_s is not None else "-"
        title = Text(
            f"{report.path}\n{report.format}, {len(report.storage_files)} storage file(s), "
            f"compression {report.compression or 'none'}, {duration}, {report.messages_read} messages"
        )
        table = Table(title=title, title_justify="left")
        table.add_column("topic")
        table.add_column("type")
        table.add_column("read", justify="right")
        table.add_column(f"listed ({report.count_source or 'no counts'})", justify="right")
        table.add_column("agree")
        for t in report.topics:
            kind = Text(t.msgtype)
            if t.undecoded_reason is not None:
                kind.append(" (raw bytes)", style="yellow")
            expected = "-" if t.expected is None else str(t.expected)
            table.add_row(Text(t.topic), kind, str(t.read), expected, _AGREES[t.agrees])
        console.print(table)
        for t in report.topics:
            if t.undecoded_reason:
                raw = f"  {t.topic}: handed on as raw bytes: {t.undecoded_reason}"
                console.print(Text(raw, style="yellow"))
        for loss in report.losses:
            where = f" at byte {loss.offset}" if loss.offset is not None else ""
            lost = f", {loss.messages_lost} messages lost" if loss.messages_lost else ""
            line = Text("  ")
            line.append(loss.kind, style="red")
            line.append(f"{where}{lost}: {loss.reason}")
            console.print(line)
