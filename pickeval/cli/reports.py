"""Commands of the report layer: `report` (a comparison report) and `reeval` (the checkpoint registry
and scheduled re-evaluation)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pickeval.cli._app import app, command


@app.command("report")
@command
def report_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    models: Annotated[list[str], typer.Option("--models", help="Checkpoint folders or picker / oracle.")],
    out: Annotated[Path, typer.Option("--out", help="The report file (.html, or .md with --format md).")],
    baseline: Annotated[str, typer.Option("--baseline", help="The model compared against.")] = "picker",
    fmt: Annotated[str, typer.Option("--format", help="html (one self-contained file) or md.")] = "html",
    figures: Annotated[
        Path | None, typer.Option("--figures", help="Also write every figure as a PNG file into this folder.")
    ] = None,
    split: Annotated[
        str | None, typer.Option("--split", help="Default: the split the checkpoints were trained on.")
    ] = None,
    run_id: Annotated[
        str | None,
        typer.Option("--run", help="The evaluation run to report (default: the newest that fits)."),
    ] = None,
    replicates: Annotated[
        int, typer.Option("--replicates", min=2, help="Bootstrap replicates, when a new evaluation runs.")
    ] = 1000,
) -> None:
    """A comparison report of MODELS against the baseline, from the `evaluations` table.

    The newest stored evaluation run holding every model is reported (`pickeval evaluate` writes
    them); without one, the evaluation runs first."""
    from pickeval.evaluate.runs import EvaluationOptions
    from pickeval.reports import build_report, write_report

    options = EvaluationOptions(n_replicates=replicates)
    report = build_report(lake, models, baseline=baseline, split=split, options=options, run_id=run_id)
    written = write_report(report, out, fmt=fmt, figures=figures)
    typer.echo(f"report: {out}")
    for line in report.headline:
        typer.echo(f"  {line}")
    if figures is not None:
        typer.echo(f"figures: {len(written) - 1} PNG files in {figures}")
