"""The ``pickeval`` command. Wiring only: every command delegates to its layer."""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, ParamSpec, TypeVar

import typer

from pickeval.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_USAGE, PickevalError, exit_code
from pickeval.features.config import FeatureConfig

if TYPE_CHECKING:
    from collections.abc import Callable


app = typer.Typer(
    name="pickeval",
    help="Logged data of multi-suction pick cells: simulate, ingest, features, evaluate.",
    no_args_is_help=True,
    add_completion=False,
)

lake_app = typer.Typer(
    name="lake",
    help="Check a lake's files and repair a damaged lake.",
    no_args_is_help=True,
    add_completion=False,
)
app.add_typer(lake_app)

# Exit codes (pickeval.errors): 0 success, 1 the work failed, 2 bad usage or configuration, 3 the lake
# is locked by another run, 130 interrupted.
_P = ParamSpec("_P")
_R = TypeVar("_R")


def _error_line(text: str) -> None:
    """One line on stderr, printed literally: paths may hold brackets that rich would read as markup."""
    typer.echo(f"error: {text}", err=True)


def command(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Map pickeval's error families to exit codes, in one place for every command."""

    @functools.wraps(fn)
    def run(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return fn(*args, **kwargs)
        except PickevalError as err:
            _error_line(str(err))
            raise typer.Exit(exit_code(err)) from err
        except KeyboardInterrupt as err:
            _error_line("interrupted; what was committed before stays committed")
            raise typer.Exit(EXIT_INTERRUPTED) from err

    return run


@app.callback()
def _root() -> None:
    """Logged data of multi-suction pick cells: simulate, ingest, features, evaluate."""


# --- sim --------------------------------------------------------------------------------------------


@app.command()
@command
def simulate(
    config: Annotated[
        list[str],
        typer.Option(
            "--config", help="Cell config TOML file, or a bundled one: item-cell.toml, package-cell.toml."
        ),
    ],
    scenes: Annotated[int, typer.Option("--scenes", min=1, help="Scenes (pick attempts) per cell.")],
    out: Annotated[Path, typer.Option("--out", help="Folder for the logs: OUT/<cell_id>/<bag>.")],
    fmt: Annotated[
        str, typer.Option("--format", help="ros2-mcap (zstd chunks), ros2-sqlite3 or ros1.")
    ] = "ros2-mcap",
    cells: Annotated[
        int, typer.Option("--cells", min=1, help="Cells per config, each with its own cell_id.")
    ] = 1,
    policy: Annotated[
        str | None, typer.Option("--policy", help="Override the policy: standard or random.")
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Override the seed of every config.")] = None,
    split_size_mb: Annotated[
        float, typer.Option("--split-size-mb", help="Start a new bag past this size.")
    ] = 512.0,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Cells simulated in parallel.")] = 1,
) -> None:
    """Run the synthetic pick cell and write real ROS 1 / ROS 2 / MCAP logs."""
    from pickeval.config import load_config as load_checked
    from pickeval.console import RichProgress, print_cell_summaries
    from pickeval.errors import ConfigError
    from pickeval.sim.config import CellConfig, load_config
    from pickeval.sim.fleet import fleet_configs, simulate_fleet
    from pickeval.sim.logwriter import FORMATS, LogWriterError

    if fmt not in FORMATS:
        typer.echo(f"error: --format must be one of {', '.join(FORMATS)}, got {fmt!r}", err=True)
        raise typer.Exit(EXIT_USAGE)
    try:
        options = {"policy": policy, "seed": seed}
        overrides = {name: value for name, value in options.items() if value is not None}
        configs = [
            load_checked(CellConfig, load_config(c), overrides=overrides, overrides_origin="command line")
            for c in config
        ]
        configs = fleet_configs(configs, cells=cells)
    except (ConfigError, ValueError) as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(EXIT_USAGE) from err
    try:
        with RichProgress(transient=True) as progress:
            summaries = simulate_fleet(
                configs,
                out,
                scenes=scenes,
                fmt=fmt,
                split_size_mb=split_size_mb,
                workers=workers,
                progress=progress,
            )
    except LogWriterError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(EXIT_FAILED) from err
    print_cell_summaries(summaries, f"Simulated {len(configs)} cell(s) into {out}")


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


# --- ingest -----------------------------------------------------------------------------------------
# (commands `inspect`, `ingest`, `export`)


@app.command("inspect")
@command
def inspect_command(
    paths: Annotated[
        list[Path],
        typer.Argument(help="Log files (.bag, .db3, .mcap), bag directories, or folders to search."),
    ],
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout.")] = False,
    decode: Annotated[
        bool, typer.Option("--decode", help="Also deserialise every message (slower; finds bad payloads).")
    ] = False,
) -> None:
    """Format, compression, duration, topics, types and counts of logs, checked against their metadata."""
    import json

    from rich.console import Console

    from pickeval.console import print_log_reports
    from pickeval.logs.inspect import inspect_paths, report_to_json

    reports, errors = inspect_paths(paths, decode=decode)
    if as_json:
        typer.echo(json.dumps([report_to_json(r) for r in reports], indent=2))
    else:
        print_log_reports(reports, Console())
    for err in errors:
        typer.echo(str(err), err=True)
    if errors:
        raise typer.Exit(EXIT_FAILED)


@app.command("export")
@command
def export_command(
    paths: Annotated[list[Path], typer.Argument(help="Log files, bag directories, or folders to search.")],
    topics: Annotated[
        list[str], typer.Option("--topics", help="Topics to export (repeat the option or list them).")
    ],
    out: Annotated[Path, typer.Option("--out", help="Folder for the Parquet tables (one per topic).")],
    start: Annotated[
        str | None, typer.Option("--start", help="ISO 8601 start (inclusive, naive = UTC).")
    ] = None,
    end: Annotated[str | None, typer.Option("--end", help="ISO 8601 end (exclusive, naive = UTC).")] = None,
) -> None:
    """Export topics of logs to typed Parquet tables; several logs get one subfolder each."""
    from pickeval.logs.export import export_paths, parse_time

    try:
        start_ns = parse_time(start) if start else None
        end_ns = parse_time(end) if end else None
    except ValueError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(EXIT_USAGE) from err
    results, errors = export_paths(paths, topics, out, start_ns=start_ns, end_ns=end_ns)
    for result in results:
        for table in result.tables:
            typer.echo(f"{table.path}: {table.rows} rows of {table.topic}")
        for topic in result.missing_topics:
            errors.append(f"{result.source}: topic {topic} is not in the log")
        for loss in result.losses:
            typer.echo(f"{result.source}: {loss.kind}: {loss.reason}", err=True)
    for line in errors:
        typer.echo(str(line), err=True)
    if errors:
        raise typer.Exit(EXIT_FAILED)


@app.command()
@command
def ingest(
    paths: Annotated[
        list[Path], typer.Argument(help="Log files, bag directories, or folders searched for logs.")
    ],
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (created if missing).")],
    topic_map: Annotated[
        Path | None,
        typer.Option("--topic-map", help="TOML topic map of the cell; default: the synthetic cell."),
    ] = None,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Sources read in parallel.")] = 2,
    engine: Annotated[str, typer.Option("--engine", help="local (process pool) or ray.")] = "local",
    force: Annotated[bool, typer.Option("--force", help="Re-ingest sources already in the lake.")] = False,
    codec: Annotated[
        str,
        typer.Option(
            "--codec",
            help="Scene-image blob codec: auto (zstd1 colour and instances, lz4 depth), zstd1, lz4, png, "
            "or pairs such as rgb=zstd1,depth=lz4.",
        ),
    ] = "auto",
) -> None:
    """Ingest pick-cell logs into the Parquet lake (idempotent: known sources are skipped)."""
    from rich.console import Console

    from pickeval.console import RichProgress, print_ingest_report
    from pickeval.errors import ConfigError
    from pickeval.ingest.pipeline import IngestOptions, ingest_sources
    from pickeval.ingest.topic_map import default_topic_map, load_topic_map
    from pickeval.schemas.images import scene_codecs

    console = Console(stderr=True)
    try:
        tmap = load_topic_map(topic_map) if topic_map is not None else default_topic_map()
        scene_codecs(codec)  # refuse a bad setting before any work starts
        options = IngestOptions(topic_map=tmap, workers=workers, engine=engine, force=force, codec=codec)
    except (ConfigError, ValueError) as err:
        console.print(f"error: {err}", highlight=False, markup=False)
        raise typer.Exit(EXIT_USAGE) from err
    with RichProgress(console) as progress:
        report = ingest_sources(paths, lake, options=options, progress=progress)
    print_ingest_report(report, console)
    for line in report.skipped_paths:
        console.print(line, highlight=False, markup=False)
    if not report.results:
        console.print(
            f"error: no logs found under {', '.join(map(str, paths))}", highlight=False, markup=False
        )
        raise typer.Exit(EXIT_FAILED)
    if report.nothing_read:
        raise typer.Exit(EXIT_FAILED)


# --- features ---------------------------------------------------------------------------------------
# (command `features`)

_FEATURE_DEFAULTS = FeatureConfig()  # the help texts show the defaults the dataclass defines


@app.command("features")
@command
def features_command(
    lake: Annotated[
        Path | None, typer.Option("--lake", help="The lake folder that `pickeval ingest` wrote.")
    ] = None,
    crop_size: Annotated[
        int | None,
        typer.Option(
            "--crop-size", help=f"Side of the square crops in px (default {_FEATURE_DEFAULTS.crop_size})."
        ),
    ] = None,
    padding: Annotated[
        int | None,
        typer.Option(
            "--padding",
            help=f"Px around the target's box, native resolution (default {_FEATURE_DEFAULTS.padding_px}).",
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            "--workers", min=1, help=f"Processes computing in parallel (default {_FEATURE_DEFAULTS.workers})."
        ),
    ] = None,
    config: Annotated[
        Path | None, typer.Option("--config", help="TOML file of feature settings; options given here win.")
    ] = None,
    crops: Annotated[
        bool | None,
        typer.Option(
            "--crops/--no-crops",
            help="Compute the crops table too "
            f"(default: {'crops' if _FEATURE_DEFAULTS.compute_crops else 'no crops'}).",
        ),
    ] = None,
    global_view: Annotated[
        bool | None, typer.Option("--global-view", help="Also crop the whole scene, for the ablation.")
    ] = None,
    list_features: Annotated[
        bool, typer.Option("--list", help="Print the expert features (name, unit, meaning) and exit.")
    ] = False,
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Recompute every feature and crop row of the current settings (other settings stay).",
        ),
    ] = False,
    engine: Annotated[str, typer.Option("--engine", help="local (process pool) or ray.")] = "local",
) -> None:
    """Expert features and crops of every executed pick not yet computed (incremental).

    Rows whose pick is gone, or whose source was re-ingested with other bytes, are removed first and
    recomputed where the pick remains."""
    from pickeval.console import RichProgress
    from pickeval.engine import Engine
    from pickeval.errors import ConfigError
    from pickeval.features import load_feature_config, run_features
    from pickeval.features.registry import feature_table_markdown

    if list_features:
        typer.echo(feature_table_markdown())
        return
    if lake is None:
        typer.echo("error: --lake is required: the lake folder that `pickeval ingest` wrote", err=True)
        raise typer.Exit(EXIT_USAGE)
    # Only the options given on the command line override the file (or the defaults).
    options = {
        "crop_size": crop_size,
        "padding_px": padding,
        "workers": workers,
        "compute_crops": crops,
        "global_view": global_view,
    }
    overrides = {name: value for name, value in options.items() if value is not None}
    try:
        settings = load_feature_config(config, overrides=overrides, overrides_origin="command line")
    except ConfigError as err:
        typer.echo(f"error: {err}", err=True)
        raise typer.Exit(EXIT_USAGE) from err
    with RichProgress(transient=True) as progress:
        report = run_features(lake, settings, progress=progress, force=force, engine=Engine.parse(engine))
    for line in report.lines():
        typer.echo(line)


# --- sql --------------------------------------------------------------------------------------------


@app.command()
@command
def sql(
    query: Annotated[str, typer.Argument(help="DuckDB SQL over the lake's views and macros.")],
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the result to this .parquet or .csv file (outside the lake)."),
    ] = None,
) -> None:
    """Query the lake with DuckDB, read-only (views and macros of the lake; --out exports).

    Views: picks, features, pick_features, pick_crops, splits, predictions, pick_predictions,
    evaluations, ...; macros such as failure_rate_by_class(), roc_auc(...). A query can neither read
    nor write files; --out writes the result outside the lake."""
    import duckdb

    from pickeval.sql import connect, export_query

    try:
        if out is not None:
            rows = export_query(lake, query, out)
            typer.echo(f"{out}: {rows} rows")
            return
        result = connect(lake).sql(query)
        if result is not None:
            result.show(max_width=200)
    except duckdb.Error as err:
        _error_line(str(err).splitlines()[0] if str(err) else type(err).__name__)
        raise typer.Exit(EXIT_USAGE) from err


# --- models -----------------------------------------------------------------------------------------
# (commands `split`, `train shallow`, `predict`, `evaluate`)

train_app = typer.Typer(
    name="train", help="Train a model on a split of the lake.", no_args_is_help=True, add_completion=False
)
app.add_typer(train_app)


@app.command("split")
@command
def split_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    name: Annotated[str, typer.Option("--name", help="Split name (an existing one grows).")] = "default",
    strategy: Annotated[
        str, typer.Option("--strategy", help="scene (default), block, time or cell.")
    ] = "scene",
    shares: Annotated[
        str, typer.Option("--shares", help="train,validation,test shares (scene and block).")
    ] = "0.7,0.15,0.15",
    salt: Annotated[str | None, typer.Option("--salt", help="Hash salt (a new salt, a new split).")] = None,
    block_minutes: Annotated[
        float | None, typer.Option("--block-minutes", help="Length of a block of consecutive scenes.")
    ] = None,
    test_from: Annotated[
        str | None, typer.Option("--test-from", help="time: ISO date or time where the test period starts.")
    ] = None,
    validation_from: Annotated[
        str | None, typer.Option("--validation-from", help="time: where the validation period starts.")
    ] = None,
    test_cells: Annotated[
        list[str] | None, typer.Option("--test-cells", help="cell: the cells held out for test.")
    ] = None,
    validation_cells: Annotated[
        list[str] | None, typer.Option("--validation-cells", help="cell: the cells held out for validation.")
    ] = None,
) -> None:
    """Assign every pick a role (train / validation / test), stored as the lake's `splits` table.

    Deterministic and append-only: re-running adds new picks by the same rule and moves none. A split
    by time or by blocks of consecutive scenes is the honest one for a claim that a model generalises."""
    from pickeval.config import load_config
    from pickeval.errors import ConfigError
    from pickeval.splits import SplitRule, make_split

    try:
        train, validation, test = (float(x) for x in shares.split(","))
    except ValueError as err:
        raise ConfigError(f"--shares {shares!r}: give three numbers, e.g. 0.7,0.15,0.15") from err
    options: dict[str, object | None] = {
        "strategy": strategy,
        "train": train,
        "validation": validation,
        "test": test,
        "salt": salt,
        "block_minutes": block_minutes,
        "test_from": test_from,
        "validation_from": validation_from,
        "test_cells": tuple(test_cells) if test_cells else None,
        "validation_cells": tuple(validation_cells) if validation_cells else None,
    }
    overrides = {k: v for k, v in options.items() if v is not None}
    rule = load_config(SplitRule, SplitRule(), overrides=overrides, overrides_origin="command line")
    for line in make_split(lake, name=name, rule=rule).lines():
        typer.echo(line)


@train_app.command("shallow")
@command
def train_shallow_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder (with features).")],
    split: Annotated[str, typer.Option("--split", help="The split to train on (`pickeval split`).")],
    out: Annotated[Path, typer.Option("--out", help="New folder for the checkpoint.")],
    config: Annotated[
        Path | None, typer.Option("--config", help="TOML of hyper-parameters (top level or [shallow]).")
    ] = None,
) -> None:
    """Train the shallow model (XGBoost on the expert features), early-stopped on validation AUC."""
    from pickeval.models import load_shallow_config, train_shallow

    model = train_shallow(lake, split=split, out=out, config=load_shallow_config(config))
    meta = model.meta
    best = meta.extra["best_iteration"]
    typer.echo(f"{out}: model {meta.name} {meta.content_hash[:12]}, best round {best}")
    typer.echo(
        f"validation: AUC {meta.validation['auc']:.3f}, log loss {meta.validation['log_loss']:.3f} "
        f"on {int(meta.validation['n'])} picks"
    )


@app.command("predict")
@command
def predict_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    model: Annotated[str, typer.Option("--model", help="Checkpoint folder, or picker / oracle.")],
    split: Annotated[str | None, typer.Option("--split", help="Score only the picks of this split.")] = None,
    role: Annotated[str | None, typer.Option("--role", help="Of the split, only this role.")] = None,
) -> None:
    """Write the model's scores of the lake's picks to the `predictions` table (new picks only)."""
    from pickeval.models import predict

    for line in predict(lake, model, split=split, role=role).lines():
        typer.echo(line)


@app.command("evaluate")
@command
def evaluate_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    models: Annotated[list[str], typer.Option("--models", help="Checkpoint folders or picker / oracle.")],
    baseline: Annotated[str, typer.Option("--baseline", help="The model compared against.")] = "picker",
    split: Annotated[
        str | None, typer.Option("--split", help="Default: the split the checkpoints were trained on.")
    ] = None,
    role: Annotated[str, typer.Option("--role", help="train, validation or test.")] = "test",
    acceptance: Annotated[
        float | None, typer.Option("--acceptance", help="The baseline's operating acceptance (default 0.8).")
    ] = None,
    baseline_threshold: Annotated[
        float | None, typer.Option("--baseline-threshold", help="Or the score the cell runs the baseline at.")
    ] = None,
    slices: Annotated[
        list[str] | None, typer.Option("--slice", help="Extra slice: a column of the pick_features view.")
    ] = None,
    replicates: Annotated[int, typer.Option("--replicates", min=1, help="Bootstrap replicates.")] = 1000,
    as_json: Annotated[bool, typer.Option("--json", help="Machine-readable output on stdout.")] = False,
) -> None:
    """Every metric of every model on the same picks, stored in the `evaluations` table."""
    import json

    from pickeval.config import load_config
    from pickeval.evaluate.runs.run import EvaluationOptions, evaluate_models

    defaults = EvaluationOptions()
    overrides: dict[str, object] = {"n_replicates": replicates}
    if acceptance is not None:
        overrides["acceptance"] = acceptance
    if baseline_threshold is not None:
        overrides["baseline_threshold"] = baseline_threshold
    if slices:
        overrides["slices"] = (*defaults.slices, *slices)
    options = load_config(EvaluationOptions, defaults, overrides=overrides, overrides_origin="command line")
    run = evaluate_models(lake, models, baseline=baseline, split=split, role=role, options=options)
    if as_json:
        typer.echo(json.dumps(run.to_json(), indent=2, allow_nan=False, default=str))
        return
    for line in run.summary_lines():
        typer.echo(line)


# --- lake -------------------------------------------------------------------------------------------


@lake_app.command("check")
@command
def lake_check(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    deep: Annotated[bool, typer.Option("--deep", help="Read every data page, not only the footers.")] = False,
) -> None:
    """List the lake's damaged files (exit 1 when there are any)."""
    from pickeval.lake import Lake
    from pickeval.lake.check import check_lake

    report = check_lake(Lake(lake).path, deep=deep)
    for item in report.damaged:
        typer.echo(f"damaged: {item.path}: {item.reason}")
    typer.echo(f"{report.files_checked} files checked, {len(report.damaged)} damaged")
    if report.damaged:
        typer.echo(f"run `pickeval lake repair --lake {lake}` to set them aside and re-ingest their sources")
        raise typer.Exit(EXIT_FAILED)


@lake_app.command("repair")
@command
def lake_repair(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    deep: Annotated[bool, typer.Option("--deep", help="Read every data page, not only the footers.")] = False,
    reingest: Annotated[
        bool, typer.Option("--reingest/--no-reingest", help="Re-ingest damaged sources from their paths.")
    ] = True,
) -> None:
    """Move damaged files to LAKE/_damaged/, mark their sources damaged, and re-ingest them."""
    from pickeval.ingest.pipeline import ingest_sources
    from pickeval.lake import Lake
    from pickeval.lake.check import repair_lake

    store = Lake(lake)
    with store.lock("pickeval lake repair"):
        report = repair_lake(store.path, deep=deep)
    for moved in report.moved:
        typer.echo(f"set aside: {moved}")
    for source_id, path in report.sources_missing.items():
        typer.echo(f"source {source_id[:12]} ({path}) no longer exists: its rows are gone from the lake")
    if reingest and report.sources_to_reingest:
        result = ingest_sources(sorted(set(report.sources_to_reingest.values())), store.path)
        for item in result.results:
            typer.echo(f"re-ingested {item.name}: {item.status} {item.message}".rstrip())
    typer.echo(f"{report.files_checked} files checked, {len(report.damaged)} damaged and set aside")


@app.command()
@command
def version() -> None:
    """Print pickeval's version and the lake format version."""
    from pickeval import __version__
    from pickeval.schemas import FORMAT_VERSION

    typer.echo(f"pickeval {__version__} (lake format_version {FORMAT_VERSION})")


def main() -> None:
    app()


if __name__ == "__main__":
    main()
