"""A macro's body is pasted into the caller's query: no name inside it may capture the caller's.

`LATERAL failure_breakdown(m.model_id, ...)` once gave every model the same counts, because the macro
joined `pick_predictions AS m` inside and the caller's `m.model_id` bound to it. Every macro of the
installed SQL files is called here through LATERAL, once with the caller's alias set to each name the
macros use inside (read from the SQL text, so a new macro or alias is covered), and once with
unqualified arguments named like the views' columns; each row must give what a call with the same
values as literals gives. Macros that take table names get a view named like each inner name.
"""

from __future__ import annotations

import functools
import re
from collections import Counter
from importlib.resources import files
from typing import TYPE_CHECKING, Any

import duckdb
import pytest

from pickeval.sql import connect_sql
from pickeval.sql.connect import SQL_FILES

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate.run import EvaluationRun

_MACRO = re.compile(r"CREATE\s+OR\s+REPLACE\s+MACRO\s+(\w+)\s*\(([^)]*)\)\s+AS\s+(TABLE\b)?", re.IGNORECASE)
_NAMES = (
    re.compile(r"\b(\w+)\s+AS\s+(?:NOT\s+MATERIALIZED\s+)?\(", re.IGNORECASE),  # CTEs
    re.compile(r"\bAS\s+(\w+)", re.IGNORECASE),  # table and column aliases
    re.compile(r"\bAS\s+\w+\s*\(([\w\s,]+)\)", re.IGNORECASE),  # column names of an alias: t(a, b)
    re.compile(r"\blambda\s+(\w+)", re.IGNORECASE),
    re.compile(r"\bWINDOW\s+(\w+)", re.IGNORECASE),
)
_KEYWORDS = {"table", "not", "materialized", "select", "with"}
_TABLE_NAME_MACROS = {"roc_auc", "auc_by"}  # their arguments name a table and columns (text constants)
_RESULT = "__caller_result"


@functools.cache
def _statements() -> tuple[str, ...]:
    con = duckdb.connect()
    sql_text = [(files("pickeval.sql") / name).read_text() for name in SQL_FILES]
    return tuple(s.query for text in sql_text for s in con.extract_statements(text))


@functools.cache
def _macros() -> dict[str, tuple[list[str], bool, str]]:
    """Macro name -> (parameter names, is a table macro, body) of every installed SQL file."""
    found = {}
    for statement in _statements():
        match = _MACRO.search(statement)
        if match:
            params = [p.split(":=")[0].strip() for p in match[2].split(",") if p.strip()]
            found[match[1]] = (params, match[3] is not None, statement[match.end() :])
    return found


def _inner_names(body: str) -> set[str]:
    """The names a macro's body binds: CTEs, aliases, an alias's column names, lambda and window names."""
    names: set[str] = set()
    text = re.sub(r"--[^\n]*", "", body)
    for pattern in _NAMES:
        for group in pattern.findall(text):
            names.update(n.strip() for n in group.split(",") if n.strip())
    return {n for n in names if n.lower() not in _KEYWORDS and not n.isdigit()}


def _aliases(con: duckdb.DuckDBPyConnection, name: str, row: tuple[Any, ...]) -> list[str]:
    """The names inside macro ``name`` other than its result's columns (which bind no table), and the
    alias that once captured (``m`` of ``pick_predictions AS m``) with its kin."""
    params, is_table, body = _macros()[name]
    outputs: set[str] = set()
    if is_table:
        call = _call(name, params, ["?"] * len(params))
        description = con.execute(f"SELECT * FROM {call}", list(row)).description
        outputs = {column[0] for column in description or ()}
    return sorted((_inner_names(body) - outputs) | {"m", "b", "p", "s", "r"})


def _specs(con: duckdb.DuckDBPyConnection) -> dict[str, list[tuple[Any, ...]]]:
    """Argument rows to call each macro with (positional, then named in the order they are declared)."""
    models = [m for (m,) in con.sql("SELECT DISTINCT model_id FROM predictions ORDER BY 1").fetchall()]
    assert len(models) == 3
    return {
        "wilson_low": [(0, 10), (3, 10), (7, 50)],
        "wilson_high": [(0, 10), (3, 10), (7, 50)],
        "failure_rate_by_class": [()],
        "failure_rate_by_day": [()],
        "outcome_mix_by_class": [()],
        "failure_rate_by_cups_on_target": [()],
        "split_picks": [(s, r) for s in ("default", None) for r in ("train", "test")],
        "acceptance_curve": [(m, "default", "test") for m in models],
        "failure_breakdown": [(m, "picker", rate, "default", "test") for m in models for rate in (0.5, 0.8)],
        "current_split": [()],
        "run_model": [("shallow",), ("picker",), ("oracle",), (models[0],)],
    }


def _call(name: str, params: list[str], values: list[str]) -> str:
    """``name(v0, v1, p2 := v2, ...)``: parameters with a default (named in the macro) by name."""
    macros = _macros()
    declared = macros[name][0]
    header = _MACRO.search(next(s for s in _statements() if re.search(rf"MACRO\s+{name}\s*\(", s)))
    assert header is not None
    named = {p.split(":=")[0].strip() for p in header[2].split(",") if ":=" in p}
    args = [f"{p} := {v}" if p in named else v for p, v in zip(declared, values, strict=True)]
    assert params == declared
    return f"{name}({', '.join(args)})"


def _direct(con: duckdb.DuckDBPyConnection, name: str, row: tuple[Any, ...]) -> Counter[tuple[Any, ...]]:
    params, is_table, _ = _macros()[name]
    call = _call(name, params, ["?"] * len(params))
    query = f"SELECT * FROM {call}" if is_table else f"SELECT {call}"
    return Counter(con.execute(query, list(row)).fetchall())


def _lateral(
    con: duckdb.DuckDBPyConnection, name: str, rows: list[tuple[Any, ...]], *, alias: str, columns: list[str]
) -> dict[int, Counter[tuple[Any, ...]]]:
    params, is_table, _ = _macros()[name]
    qualified = [f'"{alias}"."{c}"' for c in columns] if alias else [f'"{c}"' for c in columns]
    call = _call(name, params, qualified)
    names = ", ".join(['"__row"', *(f'"{c}"' for c in columns)])
    values = ", ".join(f"({', '.join(['?'] * (len(columns) + 1))})" for _ in rows)
    source = f'(VALUES {values}) AS "{alias or "driver"}"({names})'
    if is_table:
        query = (
            f'SELECT "{alias or "driver"}"."__row", {_RESULT}.* FROM {source}, LATERAL {call} AS {_RESULT}'
        )
    else:
        query = f'SELECT "{alias or "driver"}"."__row", {call} FROM {source}'
    flat = [v for k, row in enumerate(rows) for v in (k, *row)]
    out: dict[int, Counter[tuple[Any, ...]]] = {k: Counter() for k in range(len(rows))}
    for k, *rest in con.execute(query, flat).fetchall():
        out[k][tuple(rest)] += 1
    return out


def test_every_macro_is_covered(evaluated_lake: tuple[Path, EvaluationRun]) -> None:
    lake, _ = evaluated_lake
    assert set(_macros()) == set(_specs(connect_sql(lake))) | _TABLE_NAME_MACROS
    inner = set().union(*(_inner_names(body) for _, _, body in _macros().values()))
    assert "__pe_args" in inner and "__pe_m" in inner and "m" not in inner
    assert _RESULT not in inner


def _snapshot(con: duckdb.DuckDBPyConnection) -> None:
    """The views the macros read, as in-memory tables of the same rows: the hundreds of calls below
    then read memory rather than the lake's files, and bind the same names."""
    for view in ("picks", "splits", "predictions", "pick_predictions", "pick_features", "evaluations"):
        con.execute(f"CREATE TABLE snapshot_{view} AS FROM {view}")
        con.execute(f"CREATE OR REPLACE VIEW {view} AS FROM snapshot_{view}")


def test_lateral_calls_with_every_inner_name_as_the_callers_alias(
    evaluated_lake: tuple[Path, EvaluationRun],
) -> None:
    lake, _ = evaluated_lake
    con = connect_sql(lake)
    _snapshot(con)
    specs = _specs(con)
    for name, rows in specs.items():
        aliases = _aliases(con, name, rows[0])
        params = _macros()[name][0]
        expected = {k: _direct(con, name, row) for k, row in enumerate(rows)}
        if name in ("acceptance_curve", "failure_breakdown"):
            # The case that went wrong: each model has its own counts.
            assert len({frozenset(c) for c in expected.values()}) == len(rows), name
        columns = [f"arg_{p}" for p in params]
        for alias in aliases:
            assert _lateral(con, name, rows, alias=alias, columns=columns) == expected, (name, alias)
        # Unqualified arguments named like the columns of the views the macros read.
        view_columns = ["model_id", "baseline_id", "score", "split", "role", "label", "pick_id"]
        unqualified = [view_columns[k % len(view_columns)] for k in range(len(params))]
        assert _lateral(con, name, rows, alias="", columns=unqualified) == expected, (name, "unqualified")


@pytest.mark.parametrize("macro", sorted(_TABLE_NAME_MACROS))
def test_table_arguments_named_like_inner_names(
    evaluated_lake: tuple[Path, EvaluationRun], macro: str
) -> None:
    lake, _ = evaluated_lake
    con = connect_sql(lake)
    extra = ", 'model_id'" if macro == "auc_by" else ""
    con.execute("CREATE TEMP VIEW reference_rows AS SELECT * FROM pick_predictions WHERE model_id = 'picker'")
    expected = con.sql(f"FROM {macro}('reference_rows', 'label', 'score'{extra})").fetchall()
    assert expected and expected[0][-3] > 0  # picks were scored
    for inner in _aliases(con, macro, ("reference_rows", "label", "score", "model_id")[: 4 if extra else 3]):
        con.execute(f'CREATE OR REPLACE TEMP VIEW "{inner}" AS SELECT * FROM reference_rows')
        assert con.sql(f"FROM {macro}('{inner}', 'label', 'score'{extra})").fetchall() == expected, inner
        con.execute(f'DROP VIEW "{inner}"')
