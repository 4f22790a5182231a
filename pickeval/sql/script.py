"""Running an analyst's SQL text: one or several statements, in order, on one connection.

A file (or a pasted block) may define a temporary view or set a variable and then query it, so every
statement runs in order on the same connection and the last one's result is the answer. ``--``
comments and blank lines around statements are allowed anywhere, the first line included.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import duckdb

from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from pathlib import Path


_ANSWERS_ROWS = frozenset({"SELECT", "EXPLAIN", "PRAGMA", "CALL", "MULTI"})
"""Statement types whose result is rows; the others (SET, CREATE, DROP, ...) answer a status only."""


class QueryError(ConfigError):
    """The SQL cannot run: the message names the statement and DuckDB's reason (fix the query)."""


def _reason(err: duckdb.Error) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _first_line(statement: str) -> str:
    lines = [line.strip() for line in statement.splitlines()]
    code = [line for line in lines if line and not line.startswith("--")]
    return code[0] if code else ""


def run_script(
    con: duckdb.DuckDBPyConnection, text: str, *, origin: str = "the query"
) -> duckdb.DuckDBPyRelation | None:
    """Run every statement of ``text`` on ``con`` in order; the last statement's result as a relation
    (None when it returns no rows, e.g. a ``SET`` or ``CREATE``). A statement that fails raises
    `QueryError` naming ``origin`` (a file, or "the query"), the statement's number and first line."""
    try:
        statements = con.extract_statements(text)
    except duckdb.Error as err:
        msg = f"{origin}: {_reason(err)}"
        raise QueryError(msg) from err
    if not statements:
        msg = f"{origin}: holds no SQL statement (only blanks or comments); give a query such as 'FROM picks'"
        raise QueryError(msg)
    result: duckdb.DuckDBPyRelation | None = None
    for number, statement in enumerate(statements, start=1):
        try:
            if number == len(statements) and statement.type.name in _ANSWERS_ROWS:
                result = con.sql(statement.query)
            else:
                con.execute(statement)
                con.complete()  # a SELECT before the last one runs, and leaves no open result
        except duckdb.Error as err:
            where = f"statement {number} of {len(statements)} ({_first_line(statement.query)!r})"
            msg = f"{origin}, {where}: {_reason(err)}" if len(statements) > 1 else f"{origin}: {_reason(err)}"
            raise QueryError(msg) from err
    return result


def read_script(path: Path) -> str:
    """The SQL text of ``path`` (``-f FILE``), refused in one line when it cannot be read."""
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        reason = err.strerror if isinstance(err, OSError) and err.strerror else str(err)
        msg = f"--file {path}: cannot be read ({reason}); give a file of SQL text, or - for stdin"
        raise ConfigError(msg) from err
