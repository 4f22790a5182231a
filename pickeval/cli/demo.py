"""The main job on the embedded default (`pickeval demo`, `pickeval demo --quick`)."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from pickeval.cli._app import app, command
from pickeval.errors import EXIT_FAILED, ConfigError

if TYPE_CHECKING:
    from collections.abc import Callable

    from pickeval.lake import Lake

STEPS = 8
DEMO_CROP_SIZE = 96  # px: the crops the demo computes, and those its deep model finetunes on
DEMO_SPLIT = "demo-blocks"
"""The demo's split (by blocks of time); the analysts' guide is tested on a lake with this split."""


@dataclass(frozen=True)
class DemoPlan:
    """How big the demo runs: the full job, or the same path on a few hundred scenes."""

    scenes: int  # per cell
    min_scenes: int
    block_minutes: float  # blocks of time of the split: about a tote at full size, shorter when quick
    replicates: int  # bootstrap replicates of the evaluation
    quick: bool
    test_share: float = 0.15  # of the picks; the quick run keeps more for test, so it holds failures


FULL = DemoPlan(scenes=600, min_scenes=300, block_minutes=10.0, replicates=1000, quick=False)
# About one pick in 13 fails: 250 scenes per cell and a quarter for test give ~125 test picks and a
# handful of failures; fewer left some quick runs without any failure to rank.
QUICK = DemoPlan(scenes=250, min_scenes=150, block_minutes=3.0, replicates=200, quick=True, test_share=0.25)


@dataclass(frozen=True)
class DemoModel:
    """A model the demo trains: ``train(lake, split, out, plan)`` writes a checkpoint folder ``out``;
    ``missing()`` names what to install when the model's optional dependencies are absent."""

    name: str
    train: Callable[[Lake, str, Path, DemoPlan], None]
    missing: Callable[[], str] = lambda: ""


def _train_shallow(lake: Lake, split: str, out: Path, plan: DemoPlan) -> None:
    from pickeval.models import ShallowConfig, train_shallow

    # Quick: less patience and a faster rate, for the few hundred picks; the defaults are for real lakes.
    config = (
        ShallowConfig(early_stopping_rounds=20, n_estimators=300, learning_rate=0.1) if plan.quick else None
    )
    train_shallow(lake, split=split, out=out, config=config)


def _train_deep(lake: Lake, split: str, out: Path, plan: DemoPlan) -> None:
    from pickeval.cli.console import RichProgress
    from pickeval.models.deep import load_deep_config, train_deep

    # cpu-small pretrains in-domain on the split's training scenes, then finetunes on the 96 px crops
    # the demo computed; tiny is the same path in seconds (it learns little), resizing those crops.
    config = load_deep_config(
        "tiny" if plan.quick else "cpu-small",
        overrides={"finetune.crop_size": DEMO_CROP_SIZE},
        overrides_origin="pickeval demo",
    )
    with RichProgress(transient=True) as progress:
        train_deep(lake, split=split, out=out, config=config, progress=progress)


def _deep_missing() -> str:
    import importlib.util

    if importlib.util.find_spec("torch") is None or importlib.util.find_spec("safetensors") is None:
        return "torch and safetensors: pip install 'pickeval[deep]'"
    return ""


DEMO_MODELS: tuple[DemoModel, ...] = (
    DemoModel("shallow", _train_shallow),
    DemoModel("deep", _train_deep, _deep_missing),
)
"""The trained models of the demo, in report order; every checkpoint they write goes to evaluation
and report (a further model kind is one more entry)."""


def _step(k: int, text: str) -> None:
    typer.echo(f"{k}/{STEPS} {text}")


@app.command()
@command
def demo(
    out: Annotated[
        Path, typer.Option("--out", help="Working folder: logs/, lake/, models/ and the report go here.")
    ] = Path("demo-out"),
    scenes: Annotated[
        int | None,
        typer.Option(
            "--scenes",
            help="Scenes per cell (default 600, --quick 250; at least 300, --quick 150: fewer leave the "
            "block split too few blocks of time for three roles).",
        ),
    ] = None,
    quick: Annotated[
        bool, typer.Option("--quick", help="The same path on a few hundred scenes (minutes, for tests).")
    ] = False,
) -> None:
    """The main job on the embedded default: simulate, ingest, features, split, train, evaluate, report.

    Two item cells are simulated, their logs ingested, features and crops computed; the picks are
    split by blocks of time, the models trained, evaluated beside the engineered picker and the
    cell's ceiling, and a comparison report written."""
    import shutil

    from rich.console import Console

    from pickeval.cli.console import RichProgress, print_cell_summaries, print_ingest_report
    from pickeval.evaluate import EvaluationOptions, evaluate_models
    from pickeval.features import FeatureConfig, compute_features
    from pickeval.ingest import IngestOptions, ingest
    from pickeval.lake import Lake
    from pickeval.reports import build_report, write_report
    from pickeval.sim import fleet_configs, load_cell_config, simulate
    from pickeval.splits import SplitRule, make_split
    from pickeval.sql import connect_sql

    plan = QUICK if quick else FULL
    per_cell = plan.scenes if scenes is None else scenes
    if per_cell < plan.min_scenes:
        msg = (
            f"--scenes {per_cell}: at least {plan.min_scenes}{' with --quick' if quick else ''}; fewer leave "
            "the block split too few blocks of time for three roles"
        )
        raise ConfigError(msg)
    started = time.monotonic()
    console = Console()
    logs, lake_dir = out / "logs", out / "lake"
    if logs.exists():
        shutil.rmtree(logs)
    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=2)
    with RichProgress(console, transient=True) as progress:
        summaries = simulate(configs, logs, scenes=per_cell, workers=2, progress=progress)
    print_cell_summaries(summaries, f"1/{STEPS} simulated {len(configs)} cells into {logs}", console)
    _step(2, f"ingest {logs} -> {lake_dir}")
    with RichProgress(console) as progress:
        report = ingest([logs], lake_dir, options=IngestOptions(workers=2), progress=progress)
    print_ingest_report(report, console)
    if report.nothing_read:
        raise typer.Exit(EXIT_FAILED)
    lake = Lake(lake_dir)
    _step(3, f"features of {lake_dir}")
    with RichProgress(console, transient=True) as progress:
        features = compute_features(
            lake, FeatureConfig(crop_size=DEMO_CROP_SIZE, workers=2), progress=progress
        )
    for line in features.lines():
        typer.echo(line)
    _step(4, "failure rate by class: pickeval sql --lake LAKE 'SELECT * FROM failure_rate_by_class()'")
    connect_sql(lake_dir).sql("SELECT * FROM failure_rate_by_class()").show(max_width=200)
    # Consecutive scenes share a tote and its items: blocks of time, not single scenes, keep test
    # picks apart from the ones trained on (the honest default for a generalisation claim).
    split_name = DEMO_SPLIT
    split = make_split(
        lake,
        name=split_name,
        rule=SplitRule(
            strategy="block",
            block_minutes=plan.block_minutes,
            train=round(0.85 - plan.test_share, 10),
            validation=0.15,
            test=plan.test_share,
        ),
    )
    _step(5, "; ".join(split.lines()))
    checkpoints: list[Path] = []
    trained: list[str] = []
    for model in DEMO_MODELS:
        if missing := model.missing():
            typer.echo(f"6/{STEPS} skipped the {model.name} model: it needs {missing}")
            continue
        folder = out / "models" / model.name
        if folder.exists():
            shutil.rmtree(folder)  # the demo owns its folder: a rerun trains the same model again
        model.train(lake, split_name, folder, plan)
        checkpoints.append(folder)
        trained.append(model.name)
        typer.echo(f"6/{STEPS} trained the {model.name} model into {folder}")
    names = ", ".join(trained)
    _step(7, f"test picks of {split_name}: engineered picker (baseline), {names}, ceiling")
    options = EvaluationOptions(n_replicates=plan.replicates)
    run = evaluate_models(
        lake, [*checkpoints, "oracle"], baseline="picker", split=split_name, options=options
    )
    for line in run.summary_lines():
        typer.echo(line)
    comparison = build_report(
        lake, [*checkpoints, "oracle"], baseline="picker", split=split_name, run_id=run.run_id
    )
    page, markdown = out / "report.html", out / "report.md"
    write_report(comparison, page)
    write_report(comparison, markdown, fmt="md")
    _step(8, f"report: {page.resolve()} (Markdown: {markdown})")
    for line in comparison.headline:
        typer.echo(f"  {line}")
    typer.echo(f"demo done in {time.monotonic() - started:.0f} s")
