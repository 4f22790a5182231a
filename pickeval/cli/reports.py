"""Commands of the report layer: `report` (a comparison report) and `reeval` (the checkpoint registry
and scheduled re-evaluation)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from pickeval.cli._app import RayAddress, app, command, engine_choice
from pickeval.cli.progress_lines import echo_line


@app.command("report")
@command
def report_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    models: Annotated[
        list[str],
        typer.Option(
            "--models", help="A checkpoint folder, picker or oracle; once per model: --models A --models B."
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help="The report file: .html, .md or .pdf (by Chromium).")],
    baseline: Annotated[str, typer.Option("--baseline", help="The model compared against.")] = "picker",
    fmt: Annotated[
        str | None, typer.Option("--format", help="html, md or pdf (default: by the suffix of --out).")
    ] = None,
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
    allow_overlap: Annotated[
        bool,
        typer.Option(
            "--allow-overlap", help="Report a run in which a model saw evaluated picks in training (flagged)."
        ),
    ] = False,
    as_of: Annotated[
        int | None,
        typer.Option(
            "--as-of",
            min=0,
            help="Report a run that read this lake version (`pickeval evaluate --as-of VERSION` makes "
            "one), its data section read at that version.",
        ),
    ] = None,
) -> None:
    """A comparison report of MODELS against the baseline, from the `evaluations` table.

    The stored evaluation run of exactly these models is reported (else the newest holding them all);
    `pickeval evaluate` writes them. A report never evaluates: without a stored run it names the
    command to run (exit 2). Its header names the lake version the run read; its data section
    shows the lake at that version."""
    from pickeval.cli.console import RichProgress
    from pickeval.reports import build_report, write_report

    with RichProgress(transient=True) as progress:
        report = build_report(
            lake,
            models,
            baseline=baseline,
            split=split,
            run_id=run_id,
            allow_overlap=allow_overlap,
            as_of=as_of,
            progress=progress,
        )
    written = write_report(report, out, fmt=fmt, figures=figures)
    typer.echo(f"report: {out}")
    for line in report.headline:
        echo_line(f"  {line}")
    if figures is not None:
        typer.echo(f"figures: {len(written) - 1} PNG files in {figures}")


def _seconds(text: str, *, option: str = "--interval", zero: bool = False) -> float:
    """``90``, ``90s``, ``10m``, ``2h`` as seconds: finite and positive (or 0, where ``zero``)."""
    import math

    from pickeval.errors import ConfigError

    units = {"s": 1.0, "m": 60.0, "h": 3600.0}
    number, unit = (text[:-1], text[-1]) if text and text[-1] in units else (text, "s")
    try:
        value = float(number) * units[unit]
    except ValueError as err:
        raise ConfigError(f"{option} {text!r}: give a duration such as 90s, 10m or 1h") from err
    if not math.isfinite(value) or value < 0 or (value == 0 and not zero) or value > 366 * 86400:
        least = "0 or more" if zero else "positive"
        raise ConfigError(f"{option} {text!r}: give a {least} duration of at most a year, such as 10m")
    return value


@app.command("reeval")
@command
def reeval_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (features and a split).")],
    checkpoints: Annotated[
        Path,
        typer.Option("--checkpoints", help="Folder tree of checkpoints (folders with pickeval-model.json)."),
    ],
    split: Annotated[
        str | None, typer.Option("--split", help="The split whose test picks are the frozen test set.")
    ] = None,
    baseline: Annotated[str, typer.Option("--baseline", help="The model compared against.")] = "picker",
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Folder of leaderboard.html and .md (default: --checkpoints)."),
    ] = None,
    engine: Annotated[
        str, typer.Option("--engine", help="local or ray: where checkpoints are scored.")
    ] = "local",
    ray_address: RayAddress = None,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Checkpoints scored at once.")] = 1,
    replicates: Annotated[
        int, typer.Option("--replicates", min=2, help="Bootstrap replicates (at least 2).")
    ] = 1000,
    retry_failed: Annotated[
        bool,
        typer.Option("--retry-failed", help="Evaluate again the checkpoints recorded as failed."),
    ] = False,
    watch_: Annotated[
        bool, typer.Option("--watch", help="Run again every --interval until stopped.")
    ] = False,
    interval: Annotated[str, typer.Option("--interval", help="With --watch: 90s, 10m, 1h.")] = "10m",
    settle: Annotated[
        str,
        typer.Option(
            "--settle",
            help="A checkpoint folder whose files change within this wait is still being copied: "
            "judged next pass (0 to judge at once).",
        ),
    ] = "1s",
    as_json: Annotated[
        bool, typer.Option("--json", help="One JSON object per pass on stdout, with the standings.")
    ] = False,
) -> None:
    """Evaluate every new checkpoint once on the frozen test picks and rebuild the leaderboard.

    Exit codes: 0 every new checkpoint evaluated (or nothing new), 1 some checkpoint failed (recorded
    with its error; the others went on) or a lake-side problem deferred one to the next pass, 2 bad
    usage, 3 the lake is locked (another reeval, an ingest, features), 130 stopped by SIGTERM or
    Ctrl-C (what was recorded stays recorded)."""
    import json

    from pickeval.evaluate import EvaluationOptions
    from pickeval.reeval import ReevalResult, WatchLog, reevaluate, watch

    options: dict[str, Any] = {
        "split": split,
        "baseline": baseline,
        "out": out,
        "engine": engine_choice(engine, ray_address),
        "workers": workers,
        "options": EvaluationOptions(n_replicates=replicates),
        "retry_failed": retry_failed,
        "settle_s": _seconds(settle, option="--settle", zero=True),
    }

    def as_object(result: ReevalResult) -> None:
        typer.echo(json.dumps(result.to_json(), allow_nan=False, default=str))

    if watch_:
        seconds = _seconds(interval)
        passes = WatchLog(lambda line: echo_line(line, err=as_json))
        passes.say(f"watching {checkpoints} every {interval}; Ctrl-C or SIGTERM stops")

        def on_pass(result: ReevalResult) -> None:
            passes.finished(result)
            if as_json:
                as_object(result)

        watch(
            lake,
            checkpoints,
            interval_s=seconds,
            on_pass=on_pass,
            on_error=passes.skipped,
            log=passes.checkpoint,
            **options,
        )
        return
    result = reevaluate(lake, checkpoints, log=None if as_json else echo_line, **options)
    if as_json:
        as_object(result)
    else:
        for outcome in result.outcomes:
            if not outcome.new:
                echo_line(outcome.line())
        for line in result.lines()[len(result.outcomes) :]:
            echo_line(line)
    raise typer.Exit(result.exit_code)
