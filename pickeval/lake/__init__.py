"""The lake on disk: the one place that knows its folders, files and commit record.

``<lake>/<table>/cell_id=<cell>/date=<day>/<file>.parquet``, each table a Delta table
(``<table>/_delta_log``), plus the manifest, a Delta table too (``<lake>/manifest/``: the sources, and
the version of every table at each lake version) and ``<lake>/.pickeval.lock`` (one writer at a time).
Every layer reads and writes through this package: `Lake` for reading a snapshot's rows and scene
images, `PartWriter` and `write_atomic` for writing files, `Lake.transaction` (`Transaction`) for
committing them, `Manifest` for the sources, `lake_lock` for the writer lock.
"""

from __future__ import annotations

from pickeval.lake.images import ImageLocation, SceneImageIndex, SceneImages, index_images, iter_blobs
from pickeval.lake.layout import Partition, PartitionValueError, encode_value
from pickeval.lake.lock import lake_lock
from pickeval.lake.manifest import Manifest, ManifestEntry, SourceStatus, content_hash
from pickeval.lake.parquet import (
    DamagedFileError,
    LakeWriteError,
    PartWriter,
    WriteLayout,
    read_file,
    write_atomic,
)
from pickeval.lake.reader import MissingColumnError
from pickeval.lake.snapshot import NoSuchSnapshotError, Snapshot
from pickeval.lake.store import Lake, NotALakeError, is_lake
from pickeval.lake.transaction import Transaction

__all__ = [
    "DamagedFileError",
    "ImageLocation",
    "Lake",
    "LakeWriteError",
    "Manifest",
    "ManifestEntry",
    "MissingColumnError",
    "NoSuchSnapshotError",
    "NotALakeError",
    "PartWriter",
    "Partition",
    "PartitionValueError",
    "SceneImageIndex",
    "SceneImages",
    "Snapshot",
    "SourceStatus",
    "Transaction",
    "WriteLayout",
    "content_hash",
    "encode_value",
    "index_images",
    "is_lake",
    "iter_blobs",
    "lake_lock",
    "read_file",
    "write_atomic",
]
