"""The command tree and the one error-to-exit-code decorator every command wears."""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, ParamSpec, TypeVar

import typer

from pickeval.errors import EXIT_INTERRUPTED, PickevalError, exit_code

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

train_app = typer.Typer(
    name="train", help="Train a model on a split of the lake.", no_args_is_help=True, add_completion=False
)
app.add_typer(train_app)


# Exit codes (pickeval.errors): 0 success, 1 the work failed, 2 bad usage or configuration, 3 the lake
# is locked by another run, 130 interrupted.
_P = ParamSpec("_P")
_R = TypeVar("_R")


def error_line(text: str) -> None:
    """One line on stderr, printed literally: paths may hold brackets that rich would read as markup."""
    typer.echo(f"error: {text}", err=True)


def command(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Map pickeval's error families to exit codes, in one place for every command."""

    @functools.wraps(fn)
    def run(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            return fn(*args, **kwargs)
        except PickevalError as err:
            error_line(str(err))
            raise typer.Exit(exit_code(err)) from err
        except KeyboardInterrupt as err:
            error_line("interrupted; what was committed before stays committed")
            raise typer.Exit(EXIT_INTERRUPTED) from err

    return run


@app.callback()
def _root() -> None:
    """Logged data of multi-suction pick cells: simulate, ingest, features, evaluate."""
