"""DuckDB views and macros over a lake, for analysts: read-only, committed rows only."""

from __future__ import annotations

from pickeval.sql.connect import BASE_VIEWS, connect_sql, export_query, install_views, view_statements

__all__ = ["BASE_VIEWS", "connect_sql", "export_query", "install_views", "view_statements"]
