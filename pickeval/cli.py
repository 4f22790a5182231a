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
