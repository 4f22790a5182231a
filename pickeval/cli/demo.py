"""``pickeval demo``: prints the steps of `pickeval.demo.demo` as they run, the verdict and the report's
path last."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pickeval.cli._app import app, command

if TYPE_CHECKING:
    import pyarrow as pa
    from rich.console import Console
    from rich.table import Table

    from pickeval.demo import DemoResult, DemoStep


def _percent(share: float | None) -> str:
    """A share as a percentage of 3 significant digits (0.107142857 -> 10.7 %)."""
    return "-" if share is None else f"{100 * share:.3g} %"


def class_table(table: pa.Table) -> Table:
    """The failure rate per item class as a rich table: counts, the rate and its Wilson interval."""
    from rich.table import Table

    out = Table()
    out.add_column("class")
    out.add_column("picks", justify="right")
    out.add_column("failures", justify="right")
    out.add_column("failure rate", justify="right")
    out.add_column("95% interval (Wilson)", justify="right")
    for row in table.to_pylist():
        out.add_row(
            str(row["target_class"]),
            f"{row['n_picks']:,}",
            f"{row['n_failures']:,}",
            _percent(row["failure_rate"]),
            f"{_percent(row['failure_rate_low'])[:-2]}–{_percent(row['failure_rate_high'])}",
        )
    return out


class _StepPrinter:
    """Prints each step of the demo as it starts and what it produced when it ends."""

    def __init__(self, console: Console) -> None:
        self.console = console

    def __call__(self, step: DemoStep) -> None:
        import pyarrow as pa

        from pickeval.cli.console import print_cell_summaries, print_ingest_report
        from pickeval.demo import STEPS, TrainedModel
        from pickeval.evaluate import EvaluationRun
        from pickeval.features import FeatureRunReport
        from pickeval.ingest import IngestReport
        from pickeval.splits import SplitReport

        label = f"{step.number}/{STEPS}"
        result = step.result
        if result is None:
            if step.number != 6:  # a model's line says what was trained, or why not
                typer.echo(f"{label} {step.title}")
        elif isinstance(result, list):
            print_cell_summaries(result, step.title, self.console)
        elif isinstance(result, IngestReport):
            print_ingest_report(result, self.console)
        elif isinstance(result, FeatureRunReport | SplitReport):
            for line in result.lines():
                typer.echo(f"  {line}")
        elif isinstance(result, TrainedModel):
            if result.checkpoint is None:
                typer.echo(f"{label} {step.title}: it needs {result.skipped}")
            else:
                typer.echo(f"{label} {step.title} into {result.checkpoint}")
        elif isinstance(result, EvaluationRun):
            for line in result.summary_lines():
                typer.echo(line)
        elif isinstance(result, pa.Table):
            self.console.print(class_table(result))
        else:  # the report
            for line in result.headline:
                typer.echo(f"  {line}")


def print_result(result: DemoResult) -> None:
    """The run's time, the verdicts (the planned one first) and, last, the report's path."""
    typer.echo(f"demo done in {result.seconds:.0f} s")
    if not result.verdicts:
        typer.echo("verdict: no trained model could be judged against the picker (see the warnings above)")
    for verdict in result.verdicts:
        typer.echo(verdict.line())
    typer.echo(f"report: {result.report_html.resolve()} (Markdown: {result.report_md})")


@app.command("demo")
@command
def demo_command(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help=(
                "Working folder: logs/, lake/, models/ and the report go here. New, empty, or an earlier "
                "demo's of the same size; anything else is refused (exit 2), since its logs/ are replaced."
            ),
        ),
    ] = Path("demo-out"),
    scenes: Annotated[
        int | None,
        typer.Option(
            "--scenes",
            help="Scenes per cell instead of the planned size (2,500; --quick 250; at least 1,000, --quick "
            "150). The planned power holds for the planned size only.",
        ),
    ] = None,
    quick: Annotated[
        bool,
        typer.Option("--quick", help="The same path on a few hundred scenes (about a minute)."),
    ] = False,
) -> None:
    """The main job on the embedded default: simulate, ingest, features, split, train, evaluate, report.

    Two item cells are simulated, their logs ingested, features and crops computed; the picks are
    split by totes, the models trained, evaluated beside the engineered picker and the cell's
    ceiling, and a comparison report written. The size is planned so that DeLong's test decides the
    shallow model against the picker at p < 0.01 with high power; the verdict is printed last."""
    from rich.console import Console

    from pickeval.cli.console import RichProgress
    from pickeval.demo import demo, plan_of

    typer.echo(plan_of(quick=quick, scenes=scenes).power().line())
    console = Console()
    with RichProgress(transient=True) as progress:
        result = demo(out, quick=quick, scenes=scenes, progress=progress, on_step=_StepPrinter(console))
    print_result(result)
