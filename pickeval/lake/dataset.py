"""A lake table's committed files as one Arrow dataset: what DuckDB and polars scan.

Only the files of the committed state are listed (see `pickeval.lake.reader`), so an engine scanning
the dataset never sees a killed run's leftovers or a replaced source's old rows. Files of older
writers may lack columns: the schema is the union of every file's schema (``union_by_name``), and the
partition columns come from the folder names, as text.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow as pa
import pyarrow.dataset as ds

from pickeval.lake import storage
from pickeval.lake.parquet import open_file
from pickeval.schemas.lake import PARTITION_COLUMNS

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

PARTITIONING = ds.partitioning(pa.schema([("cell_id", pa.string()), ("date", pa.string())]), flavor="hive")


def files_dataset(paths: Sequence[Path], base: Path) -> ds.Dataset:
    """``paths`` (data files under the table folder ``base``) as one dataset with partition columns.

    Every file is opened through `open_file`, which checks its ``pickeval.format_version``.
    """
    schemas = [open_file(p).schema_arrow for p in paths]
    fields = [
        f for f in pa.unify_schemas(schemas, promote_options="permissive") if f.name not in PARTITION_COLUMNS
    ]
    filesystem, base_dir = storage.location(base)
    return ds.dataset(
        [storage.location(p)[1] for p in paths],
        schema=pa.schema([*fields, *PARTITIONING.schema]),
        format="parquet",
        partitioning=PARTITIONING,
        partition_base_dir=base_dir,
        filesystem=filesystem,
    )
