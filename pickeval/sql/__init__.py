"""DuckDB views and macros over a lake folder, for analysts.

``connect(lake)`` returns a DuckDB connection with

- one view per lake table: ``scenes``, ``segments``, ``candidates``, ``picks``, ``quarantine``, and
  ``features_all`` / ``crops_all`` (every feature set and crop setting written);
- ``features`` (the newest feature set per pick), ``crop_windows`` (crop rows without blobs),
  ``pick_features`` (picks with their outcome, features and target class name), ``pick_crops``;
- the table ``semantic_classes`` (index -> name);
- macros ``failure_rate_by_class()``, ``failure_rate_by_day()``, ``outcome_mix_by_class()``,
  ``failure_rate_by_cups_on_target()`` and ``wilson_low(k, n)`` / ``wilson_high(k, n)``.

A table that the lake does not hold yet is an empty view with the table's columns, so every query
runs on a young lake. The views read the Parquet files themselves (``hive_partitioning``,
``union_by_name``; ``cell_id`` is text and ``date`` a DATE): files added later show up in the next
query. From the DuckDB shell the same views
come from ``pickeval.sql.view_statements(lake)``.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

import duckdb
import pyarrow as pa

from pickeval.features.crop_table import CROPS_SCHEMA
from pickeval.features.registry import FEATURES_SCHEMA
from pickeval.schemas.classes import SEMANTIC_CLASSES
from pickeval.schemas.lake import TABLES

BASE_VIEWS: dict[str, tuple[str, pa.Schema]] = {
    "scenes": ("scenes", TABLES["scenes"]),
    "segments": ("segments", TABLES["segments"]),
    "candidates": ("candidates", TABLES["candidates"]),
    "picks": ("picks", TABLES["picks"]),
    "quarantine": ("quarantine", TABLES["quarantine"]),
    "features_all": ("features", FEATURES_SCHEMA),
    "crops_all": ("crops", CROPS_SCHEMA),
}
"""View name -> (lake table folder, schema used when the folder holds no file yet)."""

SQL_FILES: tuple[str, ...] = ("views.sql", "macros.sql")


def _quote(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def _has_files(folder: Path) -> bool:
    return folder.is_dir() and any(p.name.endswith(".parquet") for p in folder.glob("cell_id=*/date=*/*"))


def _with_date_type(schema: pa.Schema) -> pa.Schema:
    """``schema`` with the ``date`` partition column typed as the file views type it."""
    index = schema.get_field_index("date")
    return schema.set(index, pa.field("date", pa.date32())) if index >= 0 else schema


def _sql_text(name: str) -> str:
    return (files("pickeval.sql") / name).read_text()


def view_statements(lake: Path) -> list[str]:
    """SQL creating the base views of ``lake``'s tables that hold files, for use outside Python."""
    out = []
    for view, (folder, _) in BASE_VIEWS.items():
        if _has_files(lake / folder):
            glob = _quote(str(lake.resolve() / folder / "*" / "*" / "*.parquet"))
            out.append(
                f"CREATE OR REPLACE VIEW {view} AS SELECT * FROM "
                f"read_parquet({glob}, hive_partitioning = true, union_by_name = true, "
                "hive_types = {'cell_id': VARCHAR, 'date': DATE})"
            )
    return out


def install_views(con: duckdb.DuckDBPyConnection, lake: Path) -> None:
    """Create every view and macro of this module on ``con`` for ``lake``."""
    if not lake.is_dir():
        msg = f"{lake}: no such lake folder; pass the folder that `pickeval ingest` wrote"
        raise FileNotFoundError(msg)
    for statement in view_statements(lake):
        con.execute(statement)
    for view, (folder, schema) in BASE_VIEWS.items():
        if not _has_files(lake / folder):
            # An empty view with the table's columns, so that joins and macros bind on a young lake.
            con.from_arrow(_with_date_type(schema).empty_table()).create_view(view, replace=True)
    classes = pa.table(
        {
            "semantic_class": pa.array(range(len(SEMANTIC_CLASSES)), pa.float32()),
            "class_name": pa.array(SEMANTIC_CLASSES, pa.string()),
        }
    )
    con.from_arrow(classes).create_view("semantic_classes", replace=True)
    for name in SQL_FILES:
        con.execute(_sql_text(name))


def connect(lake: Path | str, *, database: str = ":memory:") -> duckdb.DuckDBPyConnection:
    """A DuckDB connection with the views and macros of ``lake`` installed (see the module docstring)."""
    con = duckdb.connect(database)
    install_views(con, Path(lake))
    return con
