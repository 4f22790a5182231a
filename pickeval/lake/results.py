"""Writing and reading the result tables (``splits``, ``predictions``, ``evaluations``,
``checkpoints``) of a lake.

Rows are written one file per partition through `write_atomic`, under a name that says what wrote it
and a digest of its rows (``pred-<model>-<digest>.parquet``): a file appears whole or not at all, a
re-run that has nothing new writes nothing, and no name can match an ingest part file
(``part-<hex>.parquet``), so the lake reads every result file as committed.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.compute as pc

from pickeval.lake.layout import Partition
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.schemas.lake import PARTITION_COLUMNS
from pickeval.schemas.results import RESULT_TABLES, result_file_schema

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.lake.store import Lake

__all__ = ["read_result", "write_partitioned"]

_LAYOUT = WriteLayout(row_group_size=65_536, compression_level=3)


def _digest(rows: pa.Table, key: str) -> str:
    ids = sorted(str(v) for v in rows.column(key).to_pylist())
    return hashlib.blake2b("\n".join(ids).encode(), digest_size=8).hexdigest()


def write_partitioned(lake: Lake, table: str, rows: pa.Table, *, prefix: str, key: str) -> list[Path]:
    """Write ``rows`` of result table ``table`` (partition columns included) one file per partition,
    named ``<prefix>-<digest of the key column>.parquet``; returns the files written. The caller holds
    the lake's lock."""
    schema = RESULT_TABLES[table]
    rows = rows.select(schema.names).cast(schema)
    file_schema = result_file_schema(table)
    written = []
    partitions = rows.select(list(PARTITION_COLUMNS)).group_by(list(PARTITION_COLUMNS)).aggregate([])
    for cell, day in zip(*(partitions.column(c).to_pylist() for c in PARTITION_COLUMNS), strict=True):
        mask = pc.and_(pc.equal(rows["cell_id"], cell), pc.equal(rows["date"], day))
        part = rows.filter(mask)
        path = Partition(cell, day).path(lake.path, table) / f"{prefix}-{_digest(part, key)}.parquet"
        body = part.drop_columns(list(PARTITION_COLUMNS)).cast(file_schema)
        write_atomic(body, path, _LAYOUT)  # a failed write raises LakeWriteError with the path
        written.append(path)
    return written


def read_result(lake: Lake, table: str, *, filter: pc.Expression | None = None) -> pa.Table:
    """Committed rows of result table ``table`` (an empty table of its schema when it has none)."""
    return lake.table(table, schema=RESULT_TABLES[table], filter=filter)
