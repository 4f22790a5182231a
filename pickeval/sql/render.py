"""A query's result as text: a table for the terminal, CSV, JSON or Markdown (``pickeval sql --format``).

At most ``max_rows`` rows are rendered; `Rendered.cut` says how many the result holds when rows were
left out, so that a cut is never silent. CSV and JSON keep every digit of a number (for a program);
the table is DuckDB's own rendering; Markdown shows numbers as DuckDB prints them.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import math
from dataclasses import dataclass
from datetime import date, datetime, time, timedelta
from decimal import Decimal
from typing import TYPE_CHECKING

import duckdb
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from pickeval.config.plain_text import markdown_text
from pickeval.errors import ConfigError
from pickeval.sql.script import QueryError

if TYPE_CHECKING:
    from collections.abc import Callable

FORMATS: tuple[str, ...] = ("table", "csv", "json", "markdown")
DEFAULT_MAX_ROWS: dict[str, int | None] = {"table": 100, "markdown": 100, "csv": None, "json": None}
"""Rows rendered when ``--max-rows`` is not given: a screenful for a person, everything for a program."""


@dataclass(frozen=True)
class Rendered:
    """The text of a result, and how many rows it shows of how many."""

    text: str
    shown: int
    total: int

    @property
    def cut(self) -> bool:
        return self.shown < self.total

    def cut_note(self) -> str:
        """The line that says rows were left out ('' when none were)."""
        if not self.cut:
            return ""
        return f"{self.shown} of {self.total} rows shown; --max-rows N shows more, --max-rows 0 all"


def check_format(fmt: str) -> str:
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: must be one of {', '.join(FORMATS)}"
        raise ConfigError(msg)
    return fmt


def _json_value(value: object) -> object:
    """A JSON value: NaN and infinities as null (JSON has none), bytes as base64, times as ISO text."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bytes):
        return base64.b64encode(value).decode("ascii")
    if isinstance(value, datetime | date | time):
        return value.isoformat()
    if isinstance(value, timedelta):
        return value.total_seconds()
    if isinstance(value, Decimal):
        return float(value)
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    return value


def _markdown_cell(value: object) -> str:
    # a cell's text shows as itself: no HTML, no column, no line of its own (names are text)
    return "NULL" if value is None else markdown_text(str(value))


def _markdown(table: pa.Table) -> str:
    names = table.column_names
    lines = ["| " + " | ".join(_markdown_cell(n) for n in names) + " |", "|" + "---|" * len(names)]
    for row in table.to_pylist():
        lines.append("| " + " | ".join(_markdown_cell(row[n]) for n in names) + " |")
    return "\n".join(lines) + "\n"


def csv_ready(table: pa.Table) -> pa.Table:
    """``table`` with the columns CSV cannot hold as text: lists, structs and maps as JSON, blobs as
    base64 (Arrow's CSV writer refuses them)."""
    for index, field in enumerate(table.schema):
        kind = field.type
        nested = pa.types.is_nested(kind)
        if nested or pa.types.is_binary(kind) or pa.types.is_large_binary(kind):
            values = table.column(index).to_pylist()
            text = [
                None if v is None else json.dumps(_json_value(v)) if nested else str(_json_value(v))
                for v in values
            ]
            table = table.set_column(index, field.name, pa.array(text, pa.string()))
    return table


def write_csv(table: pa.Table, sink: str | io.BytesIO, *, option: str) -> None:
    """Write ``table`` as CSV to ``sink`` (a file name or a buffer), its nested and blob columns as
    text (`csv_ready`). A column that CSV still cannot hold (an interval, ...) is refused naming it,
    and ``option`` (``--format csv``, ``--out x.csv``) in one `ConfigError` line that says what can."""
    ready = csv_ready(table)
    try:
        pacsv.write_csv(ready, sink)
    except pa.ArrowException as err:
        raise ConfigError(unwritable(ready, option, "CSV", _csv_writes)) from err


def write_parquet(table: pa.Table, sink: str, *, option: str) -> None:
    """Write ``table`` as Parquet to ``sink``; a column Parquet cannot hold is refused naming it."""
    try:
        pq.write_table(table, sink)
    except pa.ArrowException as err:
        raise ConfigError(unwritable(table, option, "Parquet", _parquet_writes)) from err


def _csv_writes(table: pa.Table) -> bool:
    try:
        pacsv.write_csv(csv_ready(table), io.BytesIO())
    except pa.ArrowException:
        return False
    return True


def _parquet_writes(table: pa.Table) -> bool:
    try:
        pq.write_table(table, io.BytesIO())
    except pa.ArrowException:
        return False
    return True


def unwritable(table: pa.Table, option: str, kind: str, writes: Callable[[pa.Table], bool]) -> str:
    """The refusal of a result ``kind`` cannot hold: it names the first column it cannot, and what can."""
    for index, field in enumerate(table.schema):
        if not writes(table.select([index])):
            return (
                f"{option}: column {field.name!r} is {field.type}, which {kind} cannot hold; cast it in "
                f"the query (CAST({field.name} AS VARCHAR)) or print it with --format json"
            )
    return f"{option}: the result cannot be written as {kind}; print it with --format json"


def _csv(table: pa.Table) -> str:
    sink = io.BytesIO()
    write_csv(table, sink, option="--format csv")
    return sink.getvalue().decode("utf-8")


def _table(table: pa.Table) -> str:
    # DuckDB's renderer, on the rows already fetched (the query runs once); it prints through Python's
    # stdout and returns nothing, so its text is taken from there.
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        duckdb.from_arrow(table).show(max_rows=max(table.num_rows, 1), max_width=200)
    return buffer.getvalue()


def render(
    result: duckdb.DuckDBPyRelation,
    *,
    fmt: str = "table",
    max_rows: int | None = None,
    origin: str = "the query",
) -> Rendered:
    """Render at most ``max_rows`` rows of ``result`` (None: `DEFAULT_MAX_ROWS` of the format; 0: all).

    A failure while the query runs (DuckDB runs it here, not when it is parsed) raises `QueryError`."""
    check_format(fmt)
    limit = DEFAULT_MAX_ROWS[fmt] if max_rows is None else (max_rows or None)
    try:
        head = result if limit is None else result.limit(limit + 1)
        table = head.to_arrow_table()
        total = table.num_rows
        if limit is not None and total > limit:
            table = table.slice(0, limit)
            (count,) = result.aggregate("count(*)").fetchall()[0]
            total = int(count)
        shown = table.num_rows
        if fmt == "table":
            text = _table(table)
        elif fmt == "csv":
            text = _csv(table)
        elif fmt == "json":
            rows = [{k: _json_value(v) for k, v in row.items()} for row in table.to_pylist()]
            text = json.dumps(rows, indent=2, allow_nan=False) + "\n"
        else:
            text = _markdown(table)
    except duckdb.Error as err:
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        msg = f"{origin}: {reason}"
        raise QueryError(msg) from err
    return Rendered(text=text, shown=shown, total=total)
