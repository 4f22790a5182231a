"""Progress where output is not a terminal: timestamped lines at start, every tenth or every
``every_s`` seconds, and finish; rich bars on a terminal; training, evaluation and report call it."""

from __future__ import annotations

import io
import re
from datetime import UTC, datetime
from typing import TYPE_CHECKING

from rich.console import Console
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.cli.console import RichProgress
from pickeval.cli.progress_lines import LineProgress, duration
from pickeval.models import train_shallow
from tests.support.model_lake import COPIED, FAST, copy_lake

if TYPE_CHECKING:
    from pathlib import Path

STAMP = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ"


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _lines(stream: io.StringIO) -> list[str]:
    return stream.getvalue().splitlines()


def test_lines_at_start_every_tenth_and_finish_each_stamped() -> None:
    stream, clock = io.StringIO(), Clock()
    moment = datetime(2026, 12, 22, 1, 2, 3, tzinfo=UTC)
    bar = LineProgress(stream, clock=clock, now=lambda: moment)
    bar.start(300, "train shallow")
    for _ in range(300):
        clock.t += 0.5
        bar.advance(1, "validation auc 0.8")
    bar.finish("best round 212")
    lines = _lines(stream)
    assert lines[0] == "2026-12-22T01:02:03Z train shallow: started, 0/300"
    assert lines[1] == "2026-12-22T01:02:03Z train shallow: 30/300 validation auc 0.8"
    assert [line.split()[3] for line in lines[1:-1]] == [f"{30 * k}/300" for k in range(1, 11)]
    assert lines[-1] == "2026-12-22T01:02:03Z train shallow: finished 300/300 best round 212 in 2 min 30 s"


def test_a_long_step_speaks_every_interval_and_a_fast_one_stays_short() -> None:
    stream, clock = io.StringIO(), Clock()
    bar = LineProgress(stream, every_s=30.0, clock=clock)
    bar.start(None, "pretrain deep")
    for _ in range(12):  # two minutes of steps, ten seconds each, total unknown
        clock.t += 10.0
        bar.advance(1)
    bar.finish()
    counts = [line.split(": ", 1)[1] for line in _lines(stream)]
    assert counts == ["started", "3", "6", "9", "12", "finished 12 in 2 min 00 s"]
    fast, clock = io.StringIO(), Clock()
    quick = LineProgress(fast, clock=clock)
    quick.start(1000, "features")
    for _ in range(1000):  # a thousand steps within a second: only start and finish
        clock.t += 0.0005
        quick.advance(1)
    quick.finish("ok")
    assert len(_lines(fast)) == 2 and _lines(fast)[1].endswith("finished 1000/1000 ok in 0.5 s")


def test_children_speak_under_their_own_names() -> None:
    stream = io.StringIO()
    top = LineProgress(stream)
    top.start(2, "ingest 2 sources")
    for name in ("a.mcap", "b.bag"):
        child = top.child(name)
        child.advance(5)  # a child may report before it is started
        child.finish("ok")
        top.advance(1)
    top.finish()
    names = [re.sub(f"^{STAMP} ", "", line).split(":")[0] for line in _lines(stream)]
    assert names == ["ingest 2 sources", "a.mcap", "a.mcap", "b.bag", "b.bag", "ingest 2 sources"]
    assert duration(3 * 3600 + 125) == "3 h 02 min"


def test_rich_progress_draws_bars_on_a_terminal_and_lines_elsewhere() -> None:
    plain = io.StringIO()
    with RichProgress(Console(file=plain, width=100)) as progress:
        progress.start(4, "evaluate")
        progress.advance(4)
        progress.finish()
    assert re.fullmatch(
        f"{STAMP} evaluate: started, 0/4\n{STAMP} evaluate: finished 4/4 in .*\n", plain.getvalue()
    )
    terminal = io.StringIO()
    with RichProgress(Console(file=terminal, width=100, force_terminal=True)) as progress:
        progress.start(4, "evaluate")
        progress.advance(4)
        progress.finish()
    assert "evaluate" in terminal.getvalue() and not re.search(STAMP, terminal.getvalue())


def test_shallow_training_reports_its_rounds(sim_lake: Path, tmp_path: Path) -> None:
    stream = io.StringIO()
    model = train_shallow(
        sim_lake, split="default", out=tmp_path / "m", config=FAST, progress=LineProgress(stream)
    )
    lines = _lines(stream)
    best = model.meta.extra["best_iteration"]
    assert re.fullmatch(rf"{STAMP} train shallow \(\d+ picks, rounds\): started, 0/300", lines[0])
    assert lines[-1].split(": ", 1)[1].startswith("finished ") and f"best round {best}" in lines[-1]


def test_the_commands_print_progress_lines_when_not_on_a_terminal(sim_lake: Path, tmp_path: Path) -> None:
    runner = CliRunner()  # its streams are not terminals
    config = tmp_path / "fast.toml"
    config.write_text("n_estimators = 300\nearly_stopping_rounds = 20\nlearning_rate = 0.1\n")
    out = tmp_path / "shallow"
    args = ["--lake", str(sim_lake), "--split", "default", "--out", str(out), "--config", str(config)]
    trained = runner.invoke(app, ["train", "shallow", *args])
    assert trained.exit_code == 0, trained.output
    assert re.search(f"^{STAMP} train shallow .*: finished ", trained.stderr, flags=re.MULTILINE)
    assert trained.stdout.startswith(f"{out}: model shallow")  # the results stay on stdout, unstamped
    lake = tmp_path / "lake"
    copy_lake(sim_lake, lake, tables=(*COPIED, "splits"))
    args = ["--lake", str(lake), "--models", str(out), "--replicates", "50"]
    evaluated = runner.invoke(app, ["evaluate", *args])
    assert evaluated.exit_code == 0, evaluated.output
    steps = [re.sub(f"^{STAMP} ", "", line) for line in evaluated.stderr.splitlines()]
    assert steps[0].startswith("evaluate 2 models on ") and steps[0].endswith(": started, 0/3")
    assert steps[-1].startswith("evaluate 2 models on ") and ": finished 3/3" in steps[-1]
    md = tmp_path / "r.md"
    report = runner.invoke(app, ["report", "--lake", str(lake), "--models", str(out), "--out", str(md)])
    assert report.exit_code == 0, report.output
    steps = [re.sub(f"^{STAMP} ", "", line) for line in report.stderr.splitlines()]
    assert steps[0].startswith("report of run ") and steps[0].endswith(": started, 0/2")
    assert steps[-1].startswith("report of run ") and ": finished 2/2" in steps[-1]
