"""Where things are in a lake folder: tables, partitions, part files, staging, manifest, lock.

``<lake>/<table>/cell_id=<cell>/date=<YYYY-MM-DD>/part-<source_id>.parquet``. Partition values come
from logs that someone else wrote, so they never become path parts as they are: they are written with
hive-style percent-encoding (the escaping that pyarrow, DuckDB and Spark decode alike), so
``/warehouse/cell_1`` is the folder ``cell_id=%2Fwarehouse%2Fcell_1`` and every reader sees the
original id. Values that no encoding makes a sane folder name (control characters such as newline or
NUL, the empty string, more than `MAX_PARTITION_VALUE` characters) are refused with a
`PartitionValueError` that names the value and the fix.
"""

from __future__ import annotations

import re
import string
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import unquote

from pickeval.errors import LakeError

STAGING = "_staging"
DAMAGED = "_damaged"
MANIFEST_FILE = "manifest.parquet"
LOCK_FILE = ".pickeval.lock"
PART_PATTERN = re.compile(r"^part-(?P<source_id>[0-9a-f]+)(-[0-9a-f]{12})?\.parquet$")
"""An ingest part file: ``part-<source_id>.parquet``; on S3, where nothing is renamed into place,
``part-<source_id>-<token>.parquet`` (a write-once name, `pickeval.lake.transaction.write_once`)."""

MAX_PARTITION_VALUE = 128
"""Longest partition value accepted: encoded (up to 3 bytes a character) it stays under the 255-byte
limit of a file name on common file systems."""

# Left as they are: letters, digits and the few punctuation marks that no reader or shell treats
# specially. Everything else, '/', '=', '%', '.', spaces and non-ASCII included, is percent-encoded;
# '.' too, so that no value can form '.' or '..' and no folder is hidden by a leading dot.
_SAFE = frozenset(string.ascii_letters + string.digits + "-_")


class PartitionValueError(LakeError):
    """A partition value (cell id, date) that cannot name a folder."""


def encode_value(value: str, *, column: str = "cell_id") -> str:
    """The folder-safe, reversible form of a partition value (see the module docstring)."""
    if not value:
        msg = f"{column} is empty; set {column} in the log's messages or in the topic map"
        raise PartitionValueError(msg)
    if len(value) > MAX_PARTITION_VALUE:
        msg = (
            f"{column} {value[:40]!r}... has {len(value)} characters, at most {MAX_PARTITION_VALUE} are "
            f"accepted; set a shorter {column} in the topic map"
        )
        raise PartitionValueError(msg)
    if any(ch < " " or ch == "\x7f" for ch in value):
        msg = (
            f"{column} {value!r} holds control characters (newline, NUL, ...); set a printable {column} "
            "in the topic map"
        )
        raise PartitionValueError(msg)
    return "".join(ch if ch in _SAFE else "".join(f"%{b:02X}" for b in ch.encode()) for ch in value)


def decode_value(folder_value: str) -> str:
    """The partition value a folder name part stands for (inverse of `encode_value`)."""
    return unquote(folder_value)


@dataclass(frozen=True, order=True)
class Partition:
    """One ``cell_id=<cell>/date=<day>`` partition, by its decoded values."""

    cell_id: str
    date: str

    def folder(self, table: str) -> Path:
        """The partition's folder relative to the lake."""
        cell = encode_value(self.cell_id, column="cell_id")
        day = encode_value(self.date, column="date")
        return Path(table) / f"cell_id={cell}" / f"date={day}"

    def path(self, lake: Path, table: str) -> Path:
        return lake / self.folder(table)

    @classmethod
    def of_file(cls, path: Path) -> Partition:
        """The partition of a part file from its two parent folders."""
        return cls(_value(path.parent.parent.name, "cell_id"), _value(path.parent.name, "date"))


def _value(name: str, column: str) -> str:
    key, _, value = name.partition("=")
    if key != column:
        msg = f"{name!r} is not a {column}=<value> partition folder"
        raise PartitionValueError(msg)
    return decode_value(value)


def part_name(source_id: str) -> str:
    return f"part-{source_id}.parquet"


def source_of(path: Path) -> str | None:
    """The source id a part file belongs to, from its name; None for other files."""
    match = PART_PATTERN.match(path.name)
    return match["source_id"] if match else None


def staged(staging: Path, relative: Path) -> Path:
    """Where the part file ``relative`` (lake-relative) waits in a source's staging folder.

    Flat names: a staging folder holds no partition tree, so removing it after the commit is one
    directory, not dozens (directory removal dominated small commits).
    """
    return staging / "~".join(relative.parts)


def is_data_name(name: str) -> bool:
    """The name of a Parquet file readers take: hidden and temporary files (``.``/``_`` prefixes, as
    pyarrow and Spark skip them) never are, so a writer's half-written file is never read."""
    return name.endswith(".parquet") and not name.startswith((".", "_"))


def is_data_file(path: Path) -> bool:
    """A Parquet file readers take, on local disk (see `is_data_name`)."""
    return is_data_name(path.name) and path.is_file()


def partition_folders(lake: Path, table: str) -> list[Path]:
    """The ``cell_id=*/date=*`` folders of a table, sorted; empty when the table has none."""
    root = lake / table
    if not root.is_dir():
        return []
    return sorted(
        day
        for cell in root.iterdir()
        if cell.is_dir() and cell.name.startswith("cell_id=")
        for day in cell.iterdir()
        if day.is_dir() and day.name.startswith("date=")
    )


def partitions(lake: Path, table: str) -> list[Partition]:
    """The table's partitions by decoded value, sorted."""
    return sorted(Partition.of_file(folder / "x") for folder in partition_folders(lake, table))


def data_files(folder: Path) -> list[Path]:
    """The data files of one partition folder, sorted (see `is_data_file`)."""
    return sorted(p for p in folder.iterdir() if is_data_file(p)) if folder.is_dir() else []


def table_files(lake: Path, table: str) -> list[Path]:
    """Every data file of ``table`` in the lake, committed or not, sorted."""
    return [p for folder in partition_folders(lake, table) for p in data_files(folder)]


def part_files(lake: Path, table: str) -> list[Path]:
    """Every ingest part file (``part-<source_id>.parquet``) of ``table``, committed or not."""
    return [p for p in table_files(lake, table) if source_of(p)]
