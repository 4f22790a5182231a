"""The part files of one source between its reading and its commit, wherever they wait: staged on the
driver's disk (`pickeval.lake.layout.staged`), or uploaded by the worker to a lake on S3
(`pickeval.ingest.upload`). The commit cuts duplicates out of them, adds quarantine rows and adds
them to its transaction through this one interface."""

from __future__ import annotations

import shutil
import time
from typing import TYPE_CHECKING

from pickeval.ingest.results import UploadedFile
from pickeval.lake import storage
from pickeval.lake.layout import Partition, staged
from pickeval.lake.parquet import read_file, rewrite_staged, table_layout
from pickeval.lake.transaction import write_new_file
from pickeval.schemas.lake import file_schema

if TYPE_CHECKING:
    from pathlib import Path

    import pyarrow as pa

    from pickeval.ingest.results import SourceResult
    from pickeval.lake.transaction import Transaction

__all__ = ["SourceParts"]


class SourceParts:
    """The uncommitted files of ``result`` (lake-relative names, as its writer made them)."""

    def __init__(self, lake: Path, result: SourceResult) -> None:
        self.lake = lake
        self.staging = result.staging
        self.uploaded = {u.relative: u for u in result.uploaded}

    def where(self, relative: Path) -> Path:
        found = self.uploaded.get(relative)
        if found is not None:
            return found.path
        assert self.staging is not None
        return staged(self.staging, relative)

    def read(self, relative: Path) -> pa.Table:
        return read_file(self.where(relative))

    def write(self, relative: Path, rows: pa.Table, table: str) -> None:
        """``rows`` as the file ``relative`` of ``table``, in place of the uncommitted one (if any).

        An uploaded file is never written over (S3 has no rename): the rows go to a new write-once
        name and the old object, which no commit lists, is deleted."""
        if self.staging is not None:
            rewrite_staged(rows, staged(self.staging, relative), table)
            return
        old = self.uploaded.get(relative)
        stem = relative.stem  # part-<source_id>: the new name is part-<source_id>-<token>
        partition = Partition.of_file(relative)
        target = write_new_file(self.lake, table, partition, stem, rows, table_layout(table))
        size, _ = storage.file_stat(target)
        now_ms = time.time_ns() // 1_000_000
        self.uploaded[relative] = UploadedFile(relative, target, size, rows.num_rows, now_ms)
        if old is not None:
            storage.remove(old.path)

    def drop(self, relative: Path) -> None:
        """Delete the uncommitted file ``relative``."""
        found = self.uploaded.pop(relative, None)
        if found is not None:
            storage.remove(found.path)
        else:
            self.where(relative).unlink()

    def add_to(self, tx: Transaction, relative: Path) -> Path:
        """Add the file ``relative`` to ``tx`` (a staged one moved into the lake first); where it is."""
        table = relative.parts[0]
        found = self.uploaded.get(relative)
        if found is None:
            return tx.move_in(table, self.where(relative), self.lake / relative)
        tx.add_reported(
            table,
            found.path,
            size=found.size,
            rows=found.rows,
            modified_ms=found.modified_ms,
            schema=file_schema(table),
        )
        return found.path

    def remove_staging(self) -> None:
        """Delete the local staging folder (what a commit did not move into the lake)."""
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)

    def discard(self) -> None:
        """Delete every file of a source that will not be committed (skipped, held back): the staging
        folder, or the uploaded objects (which no commit lists, so no reader needs)."""
        self.remove_staging()
        for found in self.uploaded.values():
            storage.remove(found.path)
        self.uploaded.clear()
