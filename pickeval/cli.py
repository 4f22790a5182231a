"""The ``pickeval`` command. Wiring only: every command delegates to its layer."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

app = typer.Typer(
    name="pickeval",
    help="Logged data of multi-suction pick cells: simulate, ingest, features, evaluate.",
    no_args_is_help=True,
    add_completion=False,
)

# Exit codes: 0 success, 1 the work failed (e.g. nothing could be read), 2 bad usage or configuration.
EXIT_FAILED = 1
EXIT_USAGE = 2


@app.callback()
def _root() -> None:
    """Logged data of multi-suction pick cells: simulate, ingest, features, evaluate."""


# --- sim --------------------------------------------------------------------------------------------
# (commands `simulate` and `demo` are added below by pickeval.sim)

# --- ingest -----------------------------------------------------------------------------------------
# (commands `inspect`, `ingest`, `export`)


@app.command()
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
) -> None:
    """Ingest pick-cell logs into the Parquet lake (idempotent: known sources are skipped)."""
    from rich.console import Console

    from pickeval.ingest.console import RichProgress, print_report
    from pickeval.ingest.executors import EngineError
    from pickeval.ingest.pipeline import IngestOptions, ingest_sources
    from pickeval.ingest.topic_map import TopicMapError, default_topic_map, load_topic_map

    console = Console(stderr=True)
    try:
        tmap = load_topic_map(topic_map) if topic_map is not None else default_topic_map()
        options = IngestOptions(topic_map=tmap, workers=workers, engine=engine, force=force)
    except (TopicMapError, ValueError) as err:
        console.print(f"error: {err}", highlight=False, markup=False)
        raise typer.Exit(EXIT_USAGE) from err
    progress = RichProgress(console)
    try:
        report = ingest_sources(paths, lake, options=options, progress=progress)
    except (EngineError, RuntimeError) as err:
        console.print(f"error: {err}", highlight=False, markup=False)
        raise typer.Exit(EXIT_USAGE) from err
    finally:
        progress.stop()
    print_report(report, console)
    if not report.results:
        console.print(
            f"error: no logs found under {', '.join(map(str, paths))}", highlight=False, markup=False
        )
        raise typer.Exit(EXIT_FAILED)
    if report.nothing_read:
        raise typer.Exit(EXIT_FAILED)


# --- features ---------------------------------------------------------------------------------------
# (command `features`)


@app.command()
def version() -> None:
    """Print pickeval's version and the lake format version."""
    from pickeval import __version__
    from pickeval.schemas import FORMAT_VERSION

    typer.echo(f"pickeval {__version__} (lake format_version {FORMAT_VERSION})")


def main() -> None:
    app()


_ = (Path, Annotated)  # used by the commands of each layer

if __name__ == "__main__":
    main()
