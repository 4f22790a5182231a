"""DuckDB views and macros over a lake folder, for analysts.

``connect_sql(lake)`` returns a DuckDB connection with

- one view per lake table: ``scenes``, ``segments``, ``candidates``, ``picks``, ``quarantine``, and
  ``features_all`` / ``crops_all`` (every feature set and crop setting written);
- ``features`` (the newest feature set per pick), ``crop_windows`` (crop rows without blobs),
  ``candidate_features`` and ``candidate_predictions`` (every logged candidate's features and scores,
  current rows only: a scene re-ingested with other content shows none until recomputed),
  ``pick_features`` (picks with their outcome, features and target class name), ``pick_crops``;
- the table ``semantic_classes`` (index -> name);
- macros ``failure_rate_by_class()``, ``failure_rate_by_day()``, ``outcome_mix_by_class()``,
  ``failure_rate_by_cups_on_target()`` and ``wilson_low(k, n)`` / ``wilson_high(k, n)``; the AUC,
  acceptance and breakdown macros of the model layer (macros.sql);
- the newest evaluation run (runs.sql): ``latest_run``, ``run_models``, ``run_predictions``,
  ``current_split()`` and ``run_model(name)``, so that a query names no split and no model id;
- the off-policy estimates (policy.sql): ``policy_evaluations``, ``latest_policy_run``,
  ``policy_estimates`` (the newest run as a person reads it) and ``policy_vs_logging``.

A folder that is not a lake is refused (`pickeval.lake.NotALakeError`), never shown as empty views.

What the views show: the lake's committed rows as of ``connect`` (the files the manifest lists, every
file's format version checked). A source committed later shows up in a new connection; part files an
interrupted ingest moved into place before its manifest was written never show up.

Read-only: the views scan Arrow datasets that pickeval opened, and the connection has DuckDB's
external access switched off and its configuration locked, so SQL can neither read nor write any
file (``COPY ... TO``, ``read_csv('/etc/passwd')``, ``ATTACH``, ``INSTALL`` are refused). An analyst
who wants a result on disk uses `export_query` (``pickeval sql --out FILE``), which writes outside
the lake only; ``read_only=False`` gives a connection with DuckDB's defaults, for a notebook that
joins other data, and never for a lake shared by others.

A table the lake does not hold yet is an empty view with the table's columns, so every query runs on a
young lake. From the DuckDB shell the same base views come from ``view_statements(lake)``.
"""

from __future__ import annotations

from importlib.resources import files
from typing import TYPE_CHECKING

import duckdb
import pyarrow as pa
import pyarrow.dataset as ds

from pickeval.errors import ConfigError, LakeError
from pickeval.features.candidates import CANDIDATE_FEATURES_SCHEMA
from pickeval.features.crop_table import CROPS_SCHEMA
from pickeval.features.registry import FEATURES_SCHEMA
from pickeval.lake import storage
from pickeval.lake.dataset import files_dataset
from pickeval.lake.store import Lake
from pickeval.schemas.classes import SEMANTIC_CLASSES
from pickeval.schemas.lake import TABLES
from pickeval.schemas.results import RESULT_TABLES
from pickeval.sql.render import write_csv, write_parquet
from pickeval.sql.script import QueryError, run_script

if TYPE_CHECKING:
    from pathlib import Path

BASE_VIEWS: dict[str, tuple[str, pa.Schema]] = {
    "scenes": ("scenes", TABLES["scenes"]),
    "segments": ("segments", TABLES["segments"]),
    "candidates": ("candidates", TABLES["candidates"]),
    "picks": ("picks", TABLES["picks"]),
    "quarantine": ("quarantine", TABLES["quarantine"]),
    "features_all": ("features", FEATURES_SCHEMA),
    "crops_all": ("crops", CROPS_SCHEMA),
    "predictions": ("predictions", RESULT_TABLES["predictions"]),
    "splits": ("splits", RESULT_TABLES["splits"]),
    "evaluations_all": ("evaluations", RESULT_TABLES["evaluations"]),
    "checkpoints": ("checkpoints", RESULT_TABLES["checkpoints"]),
    "candidate_features_all": ("candidate_features", CANDIDATE_FEATURES_SCHEMA),
    "candidate_predictions_all": ("candidate_predictions", RESULT_TABLES["candidate_predictions"]),
    "policy_evaluations_all": ("policy_evaluations", RESULT_TABLES["policy_evaluations"]),
}
"""View name -> (lake table folder, schema used when the folder holds no file yet)."""

SQL_FILES: tuple[str, ...] = ("views.sql", "macros.sql", "runs.sql", "policy.sql")
"""Installed in this order: the views, the macros, what reads the newest evaluation run, then the
off-policy estimates of `pickeval policy-eval`."""


_READ_ONLY: dict[str, str | bool | int | float | list[str]] = {
    "enable_external_access": False,
    "autoload_known_extensions": False,
    "lock_configuration": True,
}


def _quote(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def _dataset(lake: Lake, folder: str) -> ds.Dataset | None:
    """The committed files of table ``folder`` as one Arrow dataset (None when it has none yet)."""
    paths = lake.files(folder)
    return files_dataset(paths, lake.path / folder) if paths else None


def _sql_text(name: str) -> str:
    return (files("pickeval.sql") / name).read_text()


def view_statements(lake: Path | str) -> list[str]:
    """SQL creating the base views of ``lake``'s tables that hold committed files, for the DuckDB
    shell: each view lists its files, so it shows the lake as committed now."""
    store = Lake.open(lake)
    out = []
    for view, (folder, _) in BASE_VIEWS.items():
        paths = store.files(folder)
        if paths:
            listed = ", ".join(_quote(str(p.resolve())) for p in paths)
            out.append(
                f"CREATE OR REPLACE VIEW {view} AS SELECT * REPLACE (TRY_CAST(date AS DATE) AS date) FROM "
                f"read_parquet([{listed}], hive_partitioning = true, union_by_name = true, "
                "hive_types = {'cell_id': VARCHAR, 'date': VARCHAR})"
            )
    return out


def install_views(con: duckdb.DuckDBPyConnection, lake: Path | str, *, as_of: int | None = None) -> None:
    """Create every view and macro of this module on ``con`` for ``lake`` (its snapshot ``as_of``, default
    the latest)."""
    store = Lake.open(lake, as_of=as_of)
    for view, (folder, schema) in BASE_VIEWS.items():
        dataset = _dataset(store, folder)
        # An empty view with the table's columns on a young lake, so that joins and macros bind.
        source = dataset if dataset is not None else schema.empty_table()
        con.register(f"_lake_{view}", source)
        # Dates are text in the folders ("unknown" for quarantine rows without a stamp), DATE here.
        con.execute(
            f"CREATE OR REPLACE VIEW {view} AS SELECT * REPLACE (TRY_CAST(date AS DATE) AS date) "
            f"FROM _lake_{view}"
        )
    classes = pa.table(
        {
            "semantic_class": pa.array(range(len(SEMANTIC_CLASSES)), pa.float32()),
            "class_name": pa.array(SEMANTIC_CLASSES, pa.string()),
        }
    )
    con.register("semantic_classes", classes)
    for name in SQL_FILES:
        con.execute(_sql_text(name))


def connect_sql(
    lake: Path | str, *, read_only: bool = True, as_of: int | None = None
) -> duckdb.DuckDBPyConnection:
    """A DuckDB connection with the views and macros of ``lake`` (see the module docstring), as of lake
    version ``as_of`` when given (time travel: `pickeval sql --as-of`)."""
    con = duckdb.connect(":memory:", config=_READ_ONLY if read_only else None)
    install_views(con, lake, as_of=as_of)
    return con


def export_query(
    lake: Path | str, query: str, out: Path, *, origin: str = "the query", as_of: int | None = None
) -> int:
    """Run ``query`` (one or several statements, see `run_script`) on a read-only connection of ``lake``
    and write the last one's result to ``out`` (``.parquet`` or ``.csv``); returns the rows written.
    ``out`` must lie outside the lake."""
    if storage.is_remote(out):  # else a local folder named `s3:` would get the result
        msg = f"--out {storage.uri(out)}: results are written to local disk only; give a local path"
        raise ConfigError(msg)
    store = Lake.open(lake)
    target = out.resolve()
    if target.is_relative_to(store.path.resolve()):
        msg = f"--out {out}: lies inside the lake {store.path}; write results elsewhere"
        raise ConfigError(msg)
    if out.suffix not in (".parquet", ".csv"):
        msg = f"--out {out}: the file name must end in .parquet or .csv"
        raise ConfigError(msg)
    result = run_script(connect_sql(store.path, as_of=as_of), query, origin=origin)
    if result is None:
        msg = f"{origin}: its last statement returns no rows to write to {out}; end it with a query"
        raise ConfigError(msg)
    try:
        table = result.to_arrow_table()
    except duckdb.Error as err:
        msg = f"{origin}: {str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__}"
        raise QueryError(msg) from err
    # Written beside ``out`` and renamed over it: a refused column or a full disk leaves no file
    # (nor a half one) where a reader expects the result.
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        if out.suffix == ".parquet":
            write_parquet(table, str(tmp), option=f"--out {out}")
        else:
            write_csv(table, str(tmp), option=f"--out {out}")
        tmp.replace(out)
    except OSError as err:
        msg = f"{out}: cannot be written ({err.strerror or err})"
        raise LakeError(msg) from err
    finally:
        tmp.unlink(missing_ok=True)
    rows: int = table.num_rows
    return rows
