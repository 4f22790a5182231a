"""The main job on the embedded default (`pickeval demo`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pickeval.cli._app import app, command
from pickeval.errors import EXIT_FAILED


@app.command()
@command
def demo(
    out: Annotated[
        Path, typer.Option("--out", help="Working folder: logs/ and lake/ are written here.")
    ] = Path("demo-out"),
    scenes: Annotated[
        int,
        typer.Option(
            "--scenes",
            min=300,
            help="Scenes per cell (at least 300: fewer leave the block split too few blocks of time "
            "for three roles).",
        ),
    ] = 600,
) -> None:
    """The main job on the embedded default: simulate, ingest, features, split, train, evaluate.

    Two item cells are simulated, their logs ingested, features and crops computed; the picks are
    split by blocks of time, the shallow model trained, and evaluated beside the engineered picker
    and the cell's ceiling."""
    import shutil

    from rich.console import Console

    from pickeval.console import RichProgress, print_cell_summaries, print_ingest_report
    from pickeval.evaluate.runs import evaluate_models
    from pickeval.features import FeatureConfig, run_features
    from pickeval.ingest import IngestOptions, ingest_sources
    from pickeval.models import train_shallow
    from pickeval.sim import fleet_configs, load_config, simulate_fleet
    from pickeval.splits import SplitRule, make_split
    from pickeval.sql import connect

    console = Console()
    logs, lake = out / "logs", out / "lake"
    if logs.exists():
        shutil.rmtree(logs)
    configs = fleet_configs([load_config("item-cell.toml")], cells=2)
    with RichProgress(console, transient=True) as progress:
        summaries = simulate_fleet(configs, logs, scenes=scenes, workers=2, progress=progress)
    print_cell_summaries(summaries, f"1/7 simulated {len(configs)} cells into {logs}", console)
    typer.echo(f"2/7 ingest {logs} -> {lake}")
    with RichProgress(console) as progress:
        report = ingest_sources([logs], lake, options=IngestOptions(workers=2), progress=progress)
    print_ingest_report(report, console)
    if report.nothing_read:
        raise typer.Exit(EXIT_FAILED)
    typer.echo(f"3/7 features of {lake}")
    with RichProgress(console, transient=True) as progress:
        features = run_features(lake, FeatureConfig(crop_size=96), progress=progress)
    for line in features.lines():
        typer.echo(line)
    typer.echo("4/7 failure rate by class: pickeval sql --lake LAKE 'SELECT * FROM failure_rate_by_class()'")
    connect(lake).sql("SELECT * FROM failure_rate_by_class()").show(max_width=200)
    # Consecutive scenes share a tote and its items: blocks of time, not single scenes, keep test
    # picks apart from the ones trained on (the honest default for a generalisation claim).
    split = make_split(lake, name="demo-blocks", rule=SplitRule(strategy="block"))
    typer.echo("5/7 " + "; ".join(split.lines()))
    checkpoint = out / "models" / "shallow"
    if checkpoint.exists():
        shutil.rmtree(checkpoint)  # the demo owns its folder: a rerun trains the same model again
    model = train_shallow(lake, split="demo-blocks", out=checkpoint)
    typer.echo(f"6/7 trained the shallow model into {checkpoint} (model id {model.meta.content_hash[:12]})")
    typer.echo("7/7 test picks of demo-blocks: engineered picker (baseline), shallow model, ceiling")
    run = evaluate_models(lake, [checkpoint, "oracle"], baseline="picker", split="demo-blocks")
    for line in run.summary_lines():
        typer.echo(line)
