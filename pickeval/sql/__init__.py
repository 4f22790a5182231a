"""DuckDB views and macros over a lake, for analysts: read-only, committed rows only."""

from __future__ import annotations

from pickeval.sql.connect import BASE_VIEWS, connect_sql, export_query, install_views, view_statements
from pickeval.sql.render import FORMATS, Rendered, render
from pickeval.sql.script import QueryError, read_script, run_script

__all__ = [
    "BASE_VIEWS",
    "FORMATS",
    "QueryError",
    "Rendered",
    "connect_sql",
    "export_query",
    "install_views",
    "read_script",
    "render",
    "run_script",
    "view_statements",
]
