"""Writing and reading the result tables (``splits``, ``predictions``, ``evaluations``,
``checkpoints``) of a lake.

Rows are written one file per partition, under a write-once name that says what wrote it and a
digest of its rows (``pred-<model>-<digest>-<token>.parquet``, never an ingest part file's name), and
committed in one lake transaction: a reader sees all of a call's rows or none.
"""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.compute as pc

from pickeval.lake.layout import Partition
from pickeval.lake.parquet import WriteLayout, open_file
from pickeval.lake.transaction import write_new_file
from pickeval.schemas.lake import PARTITION_COLUMNS
from pickeval.schemas.results import ADDED_COLUMNS, RESULT_TABLES, result_file_schema

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.lake.store import Lake

__all__ = ["read_result", "write_partitioned"]

_LAYOUT = WriteLayout(row_group_size=65_536, compression_level=3)


def _digest(rows: pa.Table, key: str) -> str:
    ids = sorted(str(v) for v in rows.column(key).to_pylist())
    return hashlib.blake2b("\n".join(ids).encode(), digest_size=8).hexdigest()


def write_partitioned(
    lake: Lake, table: str, rows: pa.Table, *, prefix: str, key: str, replaces: Sequence[Path] = ()
) -> list[Path]:
    """Write ``rows`` of result table ``table`` (partition columns included) one file per partition,
    named ``<prefix>-<digest of the key column>-<token>.parquet``, and commit them, with the removal
    of ``replaces`` (committed files of the table), in one transaction; returns the files written.
    The caller holds the lake's lock."""
    schema = RESULT_TABLES[table]
    rows = rows.select(schema.names).cast(schema)
    file_schema = result_file_schema(table)
    with lake.transaction(app_id=f"pickeval {table}") as tx:
        written = []
        partitions = rows.select(list(PARTITION_COLUMNS)).group_by(list(PARTITION_COLUMNS)).aggregate([])
        for cell, day in zip(*(partitions.column(c).to_pylist() for c in PARTITION_COLUMNS), strict=True):
            mask = pc.and_(pc.equal(rows["cell_id"], cell), pc.equal(rows["date"], day))
            part = rows.filter(mask)
            body = part.drop_columns(list(PARTITION_COLUMNS)).cast(file_schema)
            # a failed write raises LakeWriteError with the path, and nothing is committed
            stem = f"{prefix}-{_digest(part, key)}"
            written.append(write_new_file(lake.path, table, Partition(cell, day), stem, body, _LAYOUT))
        tx.add(table, written, schema=file_schema)
        tx.remove(table, replaces)
    return written


def read_result(lake: Lake, table: str, *, filter: pc.Expression | None = None) -> pa.Table:
    """Committed rows of result table ``table`` (an empty table of its schema when it has none).

    Files of an older pickeval that lack a column the table gained since (`ADDED_COLUMNS`) read it
    as null."""
    schema = RESULT_TABLES[table]
    added = ADDED_COLUMNS.get(table, ())
    if not added:
        return lake.table(table, schema=schema, filter=filter)
    older = {p for p in lake.files(table) if not set(added) <= set(open_file(p).schema_arrow.names)}
    if not older:
        return lake.table(table, schema=schema, filter=filter)
    rows = lake.table(table, schema=schema, files=lambda p: p not in older)
    kept = [f for f in schema if f.name not in added]
    old = lake.table(table, schema=pa.schema(kept), files=lambda p: p in older)
    for name in added:
        old = old.append_column(schema.field(name), pa.nulls(old.num_rows, schema.field(name).type))
    both = pa.concat_tables([rows, old.select(schema.names)])
    return both.filter(filter) if filter is not None else both
