"""Reading rows of lake files, with their partition columns from the files' folders.

Which files belong to the lake is the snapshot's to say (`pickeval.lake.snapshot`); this module reads
the ones it is given.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow as pa

from pickeval.errors import LakeError
from pickeval.lake.layout import Partition
from pickeval.lake.parquet import open_file, read_file
from pickeval.schemas.lake import PARTITION_COLUMNS, TABLES

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path


class MissingColumnError(LakeError):
    """A lake file lacks a column a reader needs (written by an older pickeval)."""


def read_files(
    files: Sequence[Path],
    table: str,
    *,
    columns: Sequence[str] | None = None,
    schema: pa.Schema | None = None,
) -> pa.Table:
    """``columns`` of ``files`` of ``table`` with the partition columns from their folders.

    ``schema`` (default: the lake schema of ``table``) types the result and the empty table. A file
    lacking a wanted column raises `MissingColumnError` naming it.
    """
    schema = schema if schema is not None else TABLES[table]
    wanted = list(schema.names if columns is None else columns)
    target = pa.schema([schema.field(c) for c in wanted])
    parts = []
    for path in files:
        pf = open_file(path)
        in_file = [c for c in wanted if c not in PARTITION_COLUMNS]
        missing = [c for c in in_file if c not in pf.schema_arrow.names]
        if missing:
            msg = (
                f"{path}: table {table!r} lacks column(s) {', '.join(missing)}; re-ingest its source "
                "with this pickeval (`pickeval ingest --force`) or recompute it (`pickeval features --force`)"
            )
            raise MissingColumnError(msg)
        part = read_file(path, in_file)
        partition = Partition.of_file(path)
        for column, value in (("cell_id", partition.cell_id), ("date", partition.date)):
            if column in wanted:
                part = part.append_column(column, pa.array([value] * part.num_rows, pa.string()))
        parts.append(part.select(wanted).cast(target))
    if not parts:
        return target.empty_table()
    return pa.concat_tables(parts)
