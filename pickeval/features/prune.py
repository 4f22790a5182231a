"""Rows of ``features`` and ``crops`` that no longer belong to the lake's picks, found and removed.

A row belongs while its pick is among the partition's committed picks *and* was computed from the
same source: ``pickeval ingest`` gives a changed source new rows (its old ``source_id`` is marked
``superseded`` in the manifest and its part files deleted), so a row whose ``source_id`` differs from
its pick's was computed from data the lake no longer holds, and a row whose pick is gone is an orphan.
Rows of files without a ``source_id`` column cannot show where they came from and count as stale.
``pickeval features --force`` also drops the rows of the current settings, to compute them anew.

Workers write their files under write-once names and only the driver commits them, one lake
transaction a batch, so a killed run (or its workers that went on) leaves files no snapshot lists,
never two committed rows of one key. A lake's rows put together by hand can still hold two: every row
after the first of its key, in file order, is stale too, so the next run leaves one.

Removing rows writes a new file without them (or none when none remain) and returns both: the caller
commits the removal of the old file and the addition of the new one in one transaction, so a reader
sees the old rows or the new ones, and an older snapshot keeps its file.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pickeval.lake.parquet import open_file, read_file
from pickeval.lake.transaction import write_new_file

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence
    from pathlib import Path

    from pickeval.lake.layout import Partition
    from pickeval.lake.parquet import WriteLayout

Key = tuple[object, ...]


@dataclass(frozen=True)
class FileRows:
    """The key columns of one file's rows and which of them are stale."""

    path: Path
    keys: list[Key]
    stale: list[bool]

    @property
    def kept(self) -> list[Key]:
        # A key with a null (a column the file lacks, from an older writer) never counts as done.
        return [k for k, s in zip(self.keys, self.stale, strict=True) if not s and None not in k]


@dataclass
class PruneCounts:
    rows: int = 0  # rows removed
    files_rewritten: int = 0
    files_removed: int = 0

    def add(self, other: PruneCounts) -> None:
        self.rows += other.rows
        self.files_rewritten += other.files_rewritten
        self.files_removed += other.files_removed


@dataclass
class PruneChange:
    """What pruning one partition's files means for the lake: files out, files in, the counts."""

    removed: list[Path]
    added: list[Path]
    counts: PruneCounts


def scan_partition(
    files: Sequence[Path],
    key_columns: Sequence[str],
    picks: Mapping[str, str],
    *,
    drop: Callable[[Key], bool] | None = None,
) -> list[FileRows]:
    """The rows of ``files`` (a table's committed files of one partition) and which do not belong
    (see the module docstring); reads only the key columns and ``source_id``.

    ``key_columns`` start with ``pick_id``; ``picks`` maps each committed pick of the partition to its
    ``source_id`` (empty for a partition the picks table no longer has); ``drop`` marks further rows
    as stale by their key (``--force``).
    """
    found = []
    seen: set[Key] = set()
    for path in files:
        names = set(open_file(path).schema_arrow.names)
        data = read_file(path, [c for c in (*key_columns, "source_id") if c in names])
        columns = [data.column(c).to_pylist() if c in names else [None] * data.num_rows for c in key_columns]
        keys: list[Key] = list(zip(*columns, strict=True))
        if "source_id" in names:
            sources = data.column("source_id").to_pylist()
            stale = [picks.get(str(k[0])) != s for k, s in zip(keys, sources, strict=True)]
        else:
            stale = [True] * len(keys)
        if drop is not None:
            stale = [s or drop(k) for s, k in zip(stale, keys, strict=True)]
        # A key kept earlier in this partition makes this row a duplicate.
        duplicate = []
        for key, is_stale in zip(keys, stale, strict=True):
            duplicate.append(not is_stale and key in seen)
            if not is_stale:
                seen.add(key)
        stale = [s or d for s, d in zip(stale, duplicate, strict=True)]
        found.append(FileRows(path, keys, stale))
    return found


def remove_stale(
    files: Sequence[FileRows], layout: WriteLayout, *, lake: Path, table: str, part: Partition
) -> PruneChange:
    """For each file with stale rows: the file out, and a new file of its other rows in (none when
    none remain); the caller commits both in one transaction."""
    change = PruneChange([], [], PruneCounts())
    for file in files:
        removed = sum(file.stale)
        if removed == 0:
            continue
        change.counts.rows += removed
        change.removed.append(file.path)
        if removed == len(file.keys):
            change.counts.files_removed += 1
            continue
        whole = read_file(file.path)  # the file alone: no partition columns from its path
        remaining = whole.filter(pa.array(np.logical_not(file.stale)))
        # the old name's stem first: readers tell feature sets apart by the name's prefix
        change.added.append(write_new_file(lake, table, part, file.path.stem, remaining, layout))
        change.counts.files_rewritten += 1
    return change
