"""The command tree and the one error-to-exit-code decorator every command wears."""

from __future__ import annotations

import functools
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ParamSpec, TypeVar

import typer
from typer.core import TyperGroup

from pickeval.errors import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_USAGE, PickevalError, exit_code

try:  # typer >= 0.2x carries its own copy of click
    from typer._click import exceptions as click_errors
except ImportError:  # pragma: no cover - older typer runs on click itself
    import click.exceptions as click_errors  # type: ignore[no-redef]

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from pickeval.engine import Engine


def _option_name(param: Any) -> str:
    """How the user wrote the parameter: ``--replicates`` for an option, ``PATHS`` for an argument."""
    opts = [o for o in getattr(param, "opts", ()) if o.startswith("--")] or list(getattr(param, "opts", ()))
    if getattr(param, "param_type_name", "") == "option" and opts:
        return str(opts[0])
    return str(getattr(param, "name", None) or "value").upper()


_BOUNDS = {
    "greater_than_equal": ("ge", "is below the minimum"),
    "greater_than": ("gt", "must be above"),
    "less_than_equal": ("le", "is above the maximum"),
    "less_than": ("lt", "must be below"),
}
_KINDS = {
    "int_parsing": "is not a whole number",
    "int_from_float": "is not a whole number",
    "float_parsing": "is not a number",
    "bool_parsing": "is not true or false",
}


def _bad_value(err: Exception) -> str:
    """The reason of a rejected value in the user's terms: ``0 is below the minimum 1``."""
    cause = err.__cause__
    errors = getattr(cause, "errors", None)
    if callable(errors):  # typer checks values with pydantic: its first error says what is wrong
        first = errors()[0]
        kind, value, context = first.get("type", ""), first.get("input"), first.get("ctx") or {}
        if kind in _BOUNDS:
            key, words = _BOUNDS[kind]
            return f"{value} {words} {context.get(key)}"
        if kind in _KINDS:
            return f"{value!r} {_KINDS[kind]}"
        return f"{value!r}: {str(first.get('msg', err)).lower()}"
    return str(getattr(err, "message", err)).rstrip(".")


def usage_line(err: Exception, command_path: str) -> str:
    """One line for a command-line mistake that typer found (a bad, missing or unknown option)."""
    help_hint = f"see `{command_path} --help`"
    param = getattr(err, "param", None)
    if isinstance(err, click_errors.MissingParameter) and param is not None:
        kind = "option" if getattr(param, "param_type_name", "") == "option" else "argument"
        return f"{_option_name(param)}: missing {kind}; {help_hint}"
    if isinstance(err, click_errors.BadParameter):
        name = _option_name(param) if param is not None else str(err.param_hint or "value")
        return f"{name.strip(chr(39))}: {_bad_value(err)}"
    if isinstance(err, click_errors.NoSuchOption):
        close = sorted(err.possibilities or ())
        guess = f" (did you mean {' or '.join(close)}?)" if close else ""
        return f"no such option {err.option_name}{guess}; {help_hint}"
    text = " ".join(str(getattr(err, "message", err)).split()).rstrip(".")
    return f"{text[:1].lower()}{text[1:]}{' ' if text.endswith('?') else '; '}{help_hint}"


class PickevalGroup(TyperGroup):
    """The command tree, with usage errors as one ``error:`` line and the exit code 2 (typer draws a
    boxed panel of several lines, which a log line or an alert cannot quote)."""

    def main(  # type: ignore[override]
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            code = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click_errors.NoArgsIsHelpError as err:  # `pickeval` alone, `pickeval train`: the help
            err.show()
            sys.exit(err.exit_code)
        except click_errors.UsageError as err:
            ctx = err.ctx
            path = ctx.command_path if ctx is not None else (prog_name or "pickeval")
            error_line(usage_line(err, path))
            sys.exit(EXIT_USAGE)
        except click_errors.ClickException as err:
            error_line(" ".join(err.format_message().split()))
            sys.exit(err.exit_code)
        except typer.Abort:
            error_line("aborted")
            sys.exit(EXIT_FAILED)
        sys.exit(code if isinstance(code, int) else 0)


app = typer.Typer(
    cls=PickevalGroup,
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
    """One line on stderr, printed literally: paths may hold brackets that rich would read as markup.
    A message that quotes a library's several-line text (a parser's, a native library's) is joined
    into one line, so that a log line or an alert holds all of it."""
    joined = " ".join(part.strip() for part in text.splitlines() if part.strip())
    typer.echo(f"error: {joined}", err=True)


_CREATES_LAKE: set[Callable[..., object]] = set()


def creates_lake(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Mark a command whose ``--lake`` may name a folder that is no lake yet (``ingest`` creates it);
    put it below `command`."""
    _CREATES_LAKE.add(fn)
    return fn


def _check_lake_option(value: object, *, creates: bool) -> None:
    """Refuse a ``--lake`` that is not a lake (missing, a file, an empty or unrelated folder) before
    the command runs, so that no command answers an empty result for a mistyped path; a command that
    creates a lake refuses a file only."""
    if not isinstance(value, Path):
        return
    from pickeval.lake.store import Lake, NotALakeError

    if not creates:
        Lake.open(value, origin="--lake")
    elif value.exists() and not value.is_dir():
        msg = f"--lake {value}: is a file, not a lake folder; give a lake folder or a new folder's path"
        raise NotALakeError(msg)


def command(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Map pickeval's error families to exit codes, in one place for every command; a ``lake``
    parameter (``--lake``) must name a lake unless the command `creates_lake`."""
    creates = fn in _CREATES_LAKE

    @functools.wraps(fn)
    def run(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        try:
            _check_lake_option(kwargs.get("lake"), creates=creates)
            return fn(*args, **kwargs)
        except PickevalError as err:
            error_line(str(err))
            raise typer.Exit(exit_code(err)) from err
        except KeyboardInterrupt as err:
            # A stop that knows what it kept (a reeval pass stopped by SIGTERM) says so itself.
            error_line(str(err) or "interrupted; what was committed before stays committed")
            raise typer.Exit(EXIT_INTERRUPTED) from err

    return run


@app.callback()
def _root() -> None:
    """Logged data of multi-suction pick cells: simulate, ingest, features, evaluate."""


RayAddress = Annotated[
    str | None,
    typer.Option(
        "--ray-address",
        help="With --engine ray: the Ray cluster to join (host:6379, ray://host:10001); "
        "default: RAY_ADDRESS, else a local Ray instance.",
    ),
]
"""The ``--ray-address`` option of every command that takes ``--engine``."""


def engine_choice(engine: str, ray_address: str | None) -> Engine:
    """The engine ``--engine`` names; a ``--ray-address`` becomes this process's ``RAY_ADDRESS``,
    which the Ray engine joins (a library caller sets the variable, as for any Ray program)."""
    import os

    from pickeval.engine import RAY_ADDRESS, Engine
    from pickeval.errors import EngineError

    kind = Engine.parse(engine)
    if ray_address is not None:
        if kind is not Engine.RAY:
            msg = f"--ray-address {ray_address}: only the Ray engine joins a cluster; add --engine ray"
            raise EngineError(msg)
        if not ray_address.strip():
            msg = "--ray-address: empty; give host:port of the cluster's head (or leave the option out)"
            raise EngineError(msg)
        os.environ[RAY_ADDRESS] = ray_address.strip()
    return kind
