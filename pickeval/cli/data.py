"""Commands of the data path: simulate, inspect, export, ingest, features, sql, lake, version."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from pickeval.cli._app import RayAddress, app, command, creates_lake, engine_choice, error_line, lake_app
from pickeval.errors import EXIT_FAILED
from pickeval.features.config import FeatureConfig

# --- sim --------------------------------------------------------------------------------------------


@app.command("simulate")
@command
def simulate_command(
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
        str | None,
        typer.Option(
            "--policy",
            help="Override the policy: standard, random (alias uniform), epsilon-greedy or softmax; or "
            "model:CKPT (a checkpoint folder, model:picker or model:oracle) as the picker: the closed loop.",
        ),
    ] = None,
    rule: Annotated[
        str | None,
        typer.Option(
            "--rule",
            help="With --policy model:CKPT: argmax (the best score; the default) or threshold (no pick "
            "below --threshold: the scene is logged without an attempt and the tote stays).",
        ),
    ] = None,
    threshold: Annotated[
        float | None,
        typer.Option("--threshold", help="With --rule threshold: the least score that is picked."),
    ] = None,
    epsilon: Annotated[
        float | None,
        typer.Option("--epsilon", help="epsilon-greedy: the share of uniformly drawn picks (0 .. 1)."),
    ] = None,
    temperature: Annotated[
        float | None,
        typer.Option("--temperature", help="softmax: the temperature over the picker's scores (> 0)."),
    ] = None,
    seed: Annotated[int | None, typer.Option("--seed", help="Override the seed of every config.")] = None,
    candidate_truth: Annotated[
        bool,
        typer.Option(
            "--candidate-truth",
            help="Also log every candidate's true outcome probabilities (/sim/candidate_truth, the lake's "
            "candidate_truth table; config key candidate_truth). About a quarter slower.",
        ),
    ] = False,
    split_size_mb: Annotated[
        float, typer.Option("--split-size-mb", help="Start a new bag past this size.")
    ] = 512.0,
    workers: Annotated[int, typer.Option("--workers", min=1, help="Cells simulated in parallel.")] = 1,
) -> None:
    """Run the synthetic pick cell and write real ROS 1 / ROS 2 / MCAP logs."""
    from pickeval.cli.console import RichProgress, print_cell_summaries
    from pickeval.config import load_config as load_checked
    from pickeval.errors import ConfigError
    from pickeval.loop import load_policy, parse_policy
    from pickeval.sim.config import CellConfig, load_cell_config
    from pickeval.sim.fleet import fleet_configs, simulate
    from pickeval.sim.logwriter import FORMATS

    if fmt not in FORMATS:
        raise ConfigError(f"--format {fmt!r}: choose one of {', '.join(FORMATS)}")
    model = parse_policy(policy) if policy is not None else None
    if model is None and (rule is not None or threshold is not None):
        option = "--rule" if rule is not None else "--threshold"
        raise ConfigError(f"{option} is read with --policy model:CKPT only; add it or drop {option}")
    if model is not None and (epsilon is not None or temperature is not None):
        option = "--epsilon" if epsilon is not None else "--temperature"
        raise ConfigError(
            f"{option} is read by a policy of the cell, not by --policy {policy}; drop {option}"
        )
    options = {
        "policy": policy if model is None else None,
        "seed": seed,
        "policy_epsilon": epsilon,
        "policy_temperature": temperature,
        "candidate_truth": True if candidate_truth else None,
    }
    overrides = {name: value for name, value in options.items() if value is not None}
    configs = [
        load_checked(CellConfig, load_cell_config(c), overrides=overrides, overrides_origin="command line")
        for c in config
    ]
    for option, value, owner in (
        ("--epsilon", epsilon, "epsilon-greedy"),
        ("--temperature", temperature, "softmax"),
    ):
        misread = [cfg.cell_id for cfg in configs if value is not None and cfg.policy != owner]
        if misread:
            raise ConfigError(
                f"{option} is read by policy {owner} only, and cell {misread[0]} runs another; "
                f"add --policy {owner} or drop {option}"
            )
    configs = fleet_configs(configs, cells=cells)
    picker = None
    if model is not None:
        picker = load_policy(model, rule=rule or "argmax", threshold=threshold)
    with RichProgress(transient=True) as progress:
        summaries = simulate(
            configs,
            out,
            scenes=scenes,
            fmt=fmt,
            split_size_mb=split_size_mb,
            workers=workers,
            progress=progress,
            policy=picker,
            spawn=picker is not None and not picker.forks_safely,
        )
    print_cell_summaries(summaries, f"Simulated {len(configs)} cell(s) into {out}")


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

    from pickeval.cli.console import print_log_reports
    from pickeval.logs.inspect import inspect_logs, report_to_json

    reports, errors = inspect_logs(paths, decode=decode)
    if as_json:
        typer.echo(json.dumps([report_to_json(r) for r in reports], indent=2))
    else:
        print_log_reports(reports, Console())
    for err in errors:
        error_line(str(err))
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

    start_ns = parse_time(start, option="--start") if start else None
    end_ns = parse_time(end, option="--end") if end else None
    results, errors = export_paths(paths, topics, out, start_ns=start_ns, end_ns=end_ns)
    for result in results:
        for table in result.tables:
            typer.echo(f"{table.path}: {table.rows} rows of {table.topic}")
        for topic in result.missing_topics:
            errors.append(f"{result.source}: topic {topic} is not in the log")
        for loss in result.losses:
            typer.echo(f"{result.source}: {loss.kind}: {loss.reason}", err=True)
    for line in errors:
        error_line(str(line))
    if errors:
        raise typer.Exit(EXIT_FAILED)


@app.command("ingest")
@command
@creates_lake
def ingest_command(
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
    ray_address: RayAddress = None,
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

    from pickeval.cli.console import RichProgress, print_ingest_report
    from pickeval.errors import LogReadError
    from pickeval.ingest.pipeline import IngestOptions, ingest
    from pickeval.ingest.topic_map import default_topic_map, load_topic_map
    from pickeval.schemas.images import scene_codecs

    console = Console(stderr=True)
    tmap = load_topic_map(topic_map) if topic_map is not None else default_topic_map()
    scene_codecs(codec)  # refuse a bad setting before any work starts
    kind = engine_choice(engine, ray_address)
    options = IngestOptions(topic_map=tmap, workers=workers, engine=kind, force=force, codec=codec)
    with RichProgress(console) as progress:
        report = ingest(paths, lake, options=options, progress=progress)
    print_ingest_report(report, console)
    for line in report.skipped_paths:
        console.print(line, highlight=False, markup=False)
    if not report.results:
        found = ", ".join(map(str, paths))
        msg = f"no logs found under {found}; pass .bag, .db3 or .mcap logs or folders holding them"
        raise LogReadError(msg)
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
    native_view: Annotated[
        bool | None,
        typer.Option("--native-view", help="Also crop the camera's own pixels at the pick (not resampled)."),
    ] = None,
    list_features: Annotated[
        bool, typer.Option("--list", help="Print the expert features (name, unit, meaning, notes) and exit.")
    ] = False,
    force: Annotated[
        bool,
        typer.Option(
            "--force",
            help="Recompute every feature and crop row of the current settings (other settings stay).",
        ),
    ] = False,
    engine: Annotated[str, typer.Option("--engine", help="local (process pool) or ray.")] = "local",
    candidates: Annotated[
        bool,
        typer.Option(
            "--candidates",
            help="Also compute the candidate_features table: the expert features of every logged "
            "candidate of each scene (no crops), for scoring every candidate (`pickeval predict "
            "--candidates`).",
        ),
    ] = False,
    ray_address: RayAddress = None,
) -> None:
    """Expert features and crops of every executed pick not yet computed (incremental).

    Rows whose pick is gone, or whose source was re-ingested with other bytes, are removed first and
    recomputed where the pick remains."""
    from pickeval.cli.console import RichProgress
    from pickeval.errors import ConfigError
    from pickeval.features import compute_features, load_feature_config
    from pickeval.features.registry import feature_table_markdown

    if list_features:
        typer.echo(feature_table_markdown())
        return
    if lake is None:
        raise ConfigError("--lake is required: the lake folder that `pickeval ingest` wrote")
    # Only the options given on the command line override the file (or the defaults).
    options = {
        "crop_size": crop_size,
        "padding_px": padding,
        "workers": workers,
        "compute_crops": crops,
        "global_view": global_view,
        "native_view": native_view,
    }
    overrides = {name: value for name, value in options.items() if value is not None}
    settings = load_feature_config(config, overrides=overrides, overrides_origin="command line")
    kind = engine_choice(engine, ray_address)
    with RichProgress(transient=True) as progress:
        report = compute_features(lake, settings, progress=progress, force=force, engine=kind)
    for line in report.lines():
        typer.echo(line)
    if candidates:
        from pickeval.features.candidates import compute_candidate_features

        with RichProgress(transient=True) as progress:
            more = compute_candidate_features(lake, settings, progress=progress, force=force, engine=kind)
        for line in more.lines():
            typer.echo(line)


# --- sql --------------------------------------------------------------------------------------------


@app.command("sql", context_settings={"ignore_unknown_options": True})
@command
def sql_command(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    query: Annotated[
        list[str] | None,
        typer.Argument(
            help="DuckDB SQL over the lake's views and macros (one quoted argument), or - to read it from "
            "stdin. Several statements run in order on one connection; the last one's result is printed.",
            show_default=False,
        ),
    ] = None,
    file: Annotated[
        Path | None, typer.Option("--file", "-f", help="Read the SQL from this file (- for stdin).")
    ] = None,
    fmt: Annotated[str, typer.Option("--format", help="table, csv, json or markdown.")] = "table",
    max_rows: Annotated[
        int | None,
        typer.Option(
            "--max-rows",
            min=0,
            help="Rows printed (default: 100 for table and markdown, all for csv and "
            "json; 0: all); a cut is said on stderr.",
        ),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the result to this .parquet or .csv file (outside the lake)."),
    ] = None,
    as_of: Annotated[
        int | None,
        typer.Option("--as-of", min=0, help="Read the lake as of this version (`pickeval lake history`)."),
    ] = None,
) -> None:
    """Query the lake with DuckDB, read-only (views and macros of the lake; --out exports).

    Views: picks, features, pick_features, pick_crops, splits, predictions, pick_predictions,
    evaluations, latest_run, run_predictions, ...; macros such as failure_rate_by_class(),
    roc_auc(...), current_split(), run_model('shallow'). A query can neither read nor write files;
    --out writes the result outside the lake. A query may start with a -- comment."""
    import sys

    from pickeval.errors import ConfigError
    from pickeval.sql import connect_sql, export_query, read_script, render, run_script
    from pickeval.sql.render import check_format

    check_format(fmt)
    # Unknown options reach here as text, so that a query may start with a -- comment: a word that
    # looks like an option is refused as one.
    for word in query or []:
        if word.startswith("-") and word != "-" and not any(c.isspace() for c in word):
            raise ConfigError(f"no such option: {word.split('=')[0]} (see pickeval sql --help)")
    if query and len(query) > 1:
        raise ConfigError(f"give the SQL as one quoted argument, got {len(query)} words: {' '.join(query)!r}")
    if query and file is not None:
        raise ConfigError(f"give the SQL once: as the argument or as --file {file}, not both")
    if file is not None:
        origin = "stdin" if str(file) == "-" else str(file)
        text = sys.stdin.read() if str(file) == "-" else read_script(file)
    elif query == ["-"]:
        origin, text = "stdin", sys.stdin.read()
    elif query:
        origin, text = "the query", query[0]
    else:
        raise ConfigError("give the SQL: pickeval sql --lake LAKE 'QUERY', -f FILE, or - to read stdin")
    if out is not None:
        rows = export_query(lake, text, out, origin=origin, as_of=as_of)
        typer.echo(f"{out}: {rows} rows")
        return
    result = run_script(connect_sql(lake, as_of=as_of), text, origin=origin)
    if result is None:
        return  # the last statement returns no rows (SET, CREATE VIEW, ...)
    rendered = render(result, fmt=fmt, max_rows=max_rows, origin=origin)
    typer.echo(rendered.text, nl=False)
    if rendered.cut:
        typer.echo(rendered.cut_note(), err=True)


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
    from pickeval.lake.storage import uri

    report = check_lake(Lake(lake).path, deep=deep)
    for item in report.damaged:
        typer.echo(f"damaged: {item.path}: {item.reason}")
    typer.echo(f"{report.files_checked} files checked, {len(report.damaged)} damaged")
    if report.damaged:
        shown = uri(lake)
        typer.echo(f"run `pickeval lake repair --lake {shown}` to set them aside and re-ingest their sources")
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
    from pickeval.ingest.pipeline import ingest
    from pickeval.lake import Lake
    from pickeval.lake.check import repair_lake
    from pickeval.lake.storage import uri

    store = Lake(lake)
    with store.lock("pickeval lake repair"):  # on S3 the repair's transaction holds the lake instead
        report = repair_lake(store.path, deep=deep)
    for moved in report.moved:
        typer.echo(f"set aside: {uri(moved)}")
    for source_id, path in report.sources_missing.items():
        typer.echo(f"source {source_id[:12]} ({path}) no longer exists: its rows are gone from the lake")
    if reingest and report.sources_to_reingest:
        result = ingest(sorted(set(report.sources_to_reingest.values())), store.path)
        for item in result.results:
            typer.echo(f"re-ingested {item.name}: {item.status} {item.message}".rstrip())
    typer.echo(f"{report.files_checked} files checked, {len(report.damaged)} damaged and set aside")


@lake_app.command("migrate")
@command
def lake_migrate(lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")]) -> None:
    """Convert a lake of format 4 to Delta tables in place (no data file is rewritten)."""
    from pickeval.lake import Lake
    from pickeval.lake.migrate import FORMAT4_MANIFEST, migrate_lake

    store = Lake(lake)
    with store.lock("pickeval lake migrate"):
        report = migrate_lake(store.path)
    if report.already:
        typer.echo(f"{lake}: already lake format 5 (Delta tables); nothing to do")
        return
    for table, files in sorted(report.files.items()):
        typer.echo(f"{table}: {files} files committed")
    if report.left_out:
        typer.echo(
            f"{report.left_out} files of uncommitted sources left out (`pickeval lake vacuum` removes them)"
        )
    typer.echo(
        f"{report.sources} sources carried over; the old manifest is kept as {lake / FORMAT4_MANIFEST}"
    )


@lake_app.command("vacuum")
@command
def lake_vacuum(
    lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")],
    retain: Annotated[
        int, typer.Option("--retain", min=0, help="Keep the files of the snapshots of the last HOURS.")
    ] = 168,
    apply: Annotated[
        bool, typer.Option("--apply", help="Delete the files (default: list them only).")
    ] = False,
) -> None:
    """List (or with --apply delete) files that no snapshot of the last --retain hours needs."""
    from pickeval.lake import Lake
    from pickeval.lake.vacuum import vacuum_lake

    store = Lake.open(lake, origin="--lake")
    with store.lock("pickeval lake vacuum"):
        report = vacuum_lake(store.path, retain_hours=retain, apply=apply)
    for table, files in report.files.items():
        for name in files:
            typer.echo(f"{'would delete' if report.dry_run else 'deleted'}: {table}/{name}")
    verb = "to delete (dry run: run again with --apply)" if report.dry_run else "deleted"
    typer.echo(f"{report.count} files {verb}; snapshots of the last {retain} hours stay readable")


@lake_app.command("history")
@command
def lake_history(lake: Annotated[Path, typer.Option("--lake", help="The lake folder.")]) -> None:
    """The lake's versions, newest first: what `--as-of VERSION` reads."""
    from pickeval.lake import Lake
    from pickeval.lake.vacuum import history

    store = Lake.open(lake, origin="--lake")
    for item in history(store.path):
        typer.echo(f"{item.version:>6}  {item.when:%Y-%m-%dT%H:%M:%SZ}  {item.operation}")


@app.command()
@command
def version() -> None:
    """Print pickeval's version and the lake format version."""
    from pickeval._version import __version__
    from pickeval.schemas import FORMAT_VERSION
    from pickeval.schemas.version import LAKE_FORMAT_VERSION

    typer.echo(
        f"pickeval {__version__} (lake format {LAKE_FORMAT_VERSION}, file format_version {FORMAT_VERSION})"
    )
