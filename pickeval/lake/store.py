"""`Lake`: one object for a lake folder, the way every layer reads and writes it.

>>> lake = Lake("demo-out/lake")
>>> picks = lake.table("picks", columns=["pick_id", "label"])   # committed rows only
>>> lake.partitions("picks")
[Partition(cell_id='item-cell-1', date='2026-03-02'), ...]
>>> lake.scan("picks").group_by("cell_id").agg(pl.col("label").mean()).collect()  # polars, lazily
>>> with lake.lock("pickeval features"):
...     ...                                                    # one writer at a time

The manifest is re-read whenever it changed on disk, so a long-lived `Lake` sees later commits.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow.dataset as ds

from pickeval.errors import ConfigError, LakeError
from pickeval.lake import layout
from pickeval.lake.dataset import files_dataset
from pickeval.lake.images import SceneImageIndex
from pickeval.lake.lock import lake_lock
from pickeval.lake.manifest import Manifest
from pickeval.lake.reader import committed_files, read_files
from pickeval.schemas.lake import TABLES
from pickeval.schemas.results import RESULT_TABLES

if TYPE_CHECKING:
    import contextlib
    from collections.abc import Callable, Collection, Sequence

    import polars as pl
    import pyarrow as pa
    import pyarrow.compute as pc

    from pickeval.lake.layout import Partition


KNOWN_SCHEMAS = {**TABLES, **RESULT_TABLES}
"""The tables whose schema the lake layer knows (features and crops have theirs in `pickeval.features`)."""
WRITTEN_BY: dict[str, str] = {
    **dict.fromkeys(TABLES, "run `pickeval ingest LOGS --lake LAKE`"),
    "features": "run `pickeval features --lake LAKE`",
    "crops": "run `pickeval features --lake LAKE --crops`",
    "splits": "run `pickeval split --lake LAKE`",
    "predictions": "run `pickeval predict --lake LAKE --model MODEL` (or `pickeval evaluate`)",
    "candidate_features": "run `pickeval features --lake LAKE --candidates`",
    "candidate_predictions": "run `pickeval predict --lake LAKE --model MODEL --candidates`",
    "evaluations": "run `pickeval evaluate --lake LAKE --models MODEL`",
    "checkpoints": "run `pickeval reeval --lake LAKE --checkpoints DIR`",
    "policy_evaluations": "run `pickeval policy-eval --lake LAKE --models MODEL`",
}
"""Every table of a lake and how it is written, for the messages of a reader."""


def _known_schema(lake: Path, name: str) -> pa.Schema:
    """The schema of table ``name`` when this layer knows it (ingest and result tables); a `LakeError`
    naming the tables otherwise. The feature tables' columns depend on the feature set: their layer
    passes the schema."""
    if name in KNOWN_SCHEMAS:
        return KNOWN_SCHEMAS[name]
    if name in WRITTEN_BY:
        msg = (
            f"{lake}: table {name!r} has the columns of its feature set: read it through pickeval.features "
            "or the SQL view of that name (`pickeval sql`)"
        )
        raise LakeError(msg)
    raise _unknown_table(lake, name)


def _unknown_table(lake: Path, name: str) -> LakeError:
    return LakeError(f"{lake}: no table {name!r}; the tables are {', '.join(WRITTEN_BY)}")


LAKE_FOLDERS: tuple[str, ...] = tuple(WRITTEN_BY)
"""Table folders of which any one (beside the manifest) makes a folder a lake: a lake written before
its first manifest, or by the writers of features and results alone, is still a lake."""


class NotALakeError(LakeError, ConfigError):
    """The folder given as a lake is missing, a file, or holds no lake: bad usage (exit 2), since the
    fix is a different path on the command line (or an ingest first)."""


def is_lake(path: Path) -> bool:
    """Whether ``path`` holds a lake: its manifest, or at least one of its table folders."""
    return (path / layout.MANIFEST_FILE).is_file() or any((path / name).is_dir() for name in LAKE_FOLDERS)


class Lake:
    """A lake folder (see `pickeval.lake`); `Lake.open` for a folder that must already be a lake."""

    def __init__(self, path: Path | str, *, create: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            msg = f"{self.path}: is a file, not a lake folder; pass the folder that `pickeval ingest` wrote"
            raise NotALakeError(msg)
        if create:
            try:
                self.path.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                msg = f"{self.path}: cannot create the lake folder ({err.strerror or err})"
                raise LakeError(msg) from err
        elif not self.path.is_dir():
            msg = f"{self.path}: no such lake folder; run `pickeval ingest LOGS --lake {self.path}` first"
            raise NotALakeError(msg)
        self._manifest: Manifest | None = None
        self._manifest_stamp: tuple[int, int] | None = None

    @classmethod
    def open(cls, path: Path | str, *, origin: str = "") -> Lake:
        """The lake at ``path``, refused with `NotALakeError` when the folder is missing, a file, or
        not a lake (an empty or unrelated folder would otherwise read as a lake without rows).

        ``origin`` (e.g. ``"--lake"``) names where the path came from, first in the message.
        """
        where = f"{origin} {path}" if origin else str(path)
        folder = Path(path)
        fix = f"give the folder `pickeval ingest` wrote, or make one: `pickeval ingest LOGS --lake {path}`"
        if not folder.exists():
            msg = f"{where}: no such lake folder; {fix}"
        elif not folder.is_dir():
            msg = f"{where}: is a file, not a lake folder; {fix}"
        elif not is_lake(folder):
            msg = f"{where}: not a lake (no {layout.MANIFEST_FILE} and no table folder such as picks/); {fix}"
        else:
            return cls(folder)
        raise NotALakeError(msg)

    def __repr__(self) -> str:
        return f"Lake({str(self.path)!r})"

    # --- the commit record ----------------------------------------------------------------------------
    @property
    def manifest(self) -> Manifest:
        """The manifest as on disk now (re-read when the file changed)."""
        path = self.path / layout.MANIFEST_FILE
        try:
            stat = path.stat()
            stamp: tuple[int, int] | None = (stat.st_mtime_ns, stat.st_size)
        except FileNotFoundError:
            stamp = None
        if self._manifest is None or stamp != self._manifest_stamp:
            self._manifest = Manifest.load(self.path)
            self._manifest_stamp = stamp
        return self._manifest

    def committed_sources(self) -> set[str]:
        return self.manifest.committed_ids()

    def lock(self, purpose: str) -> contextlib.AbstractContextManager[None]:
        """The lake's writer lock (`LakeLockedError` when another run holds it)."""
        return lake_lock(self.path, purpose)

    # --- reading ----------------------------------------------------------------------------------------
    def partitions(self, table: str) -> list[Partition]:
        return layout.partitions(self.path, table)

    def files(self, table: str, *, partitions: Collection[Partition] | None = None) -> list[Path]:
        """The committed data files of ``table``."""
        return committed_files(self.path, table, self.committed_sources(), partitions=partitions)

    def table(
        self,
        name: str,
        *,
        columns: Sequence[str] | None = None,
        partitions: Collection[Partition] | None = None,
        filter: pc.Expression | None = None,
        schema: pa.Schema | None = None,
        files: Callable[[Path], bool] | None = None,
    ) -> pa.Table:
        """Committed rows of table ``name`` with its partition columns.

        ``columns`` selects columns; ``partitions`` restricts the read to those partitions;
        ``filter`` is a pyarrow expression applied to the rows read; ``schema`` types a table whose
        schema the lake does not know (features, crops); ``files`` keeps the data files for which it
        holds (files of another feature set may lack columns of this one). Without ``schema``, a result
        table not written yet and an unknown name are a `LakeError` that says what to run.
        """
        if schema is None:
            schema = _known_schema(self.path, name)
            if name in RESULT_TABLES and not layout.partition_folders(self.path, name):
                msg = f"{self.path}: table {name!r} is not written yet; {WRITTEN_BY[name]} to write it"
                raise LakeError(msg)
        paths = self.files(name, partitions=partitions)
        if files is not None:
            paths = [p for p in paths if files(p)]
        rows = read_files(paths, name, columns=columns, schema=schema)
        return rows.filter(filter) if filter is not None else rows

    def dataset(self, name: str, *, schema: pa.Schema | None = None) -> ds.Dataset:
        """The committed files of table ``name`` as one Arrow dataset, for any engine that scans one.

        A table with no committed file yet is an empty dataset of ``schema`` (default: the lake's
        schema of ``name``); `LakeError` names the command that writes it when neither is known.
        """
        if name not in WRITTEN_BY:
            raise _unknown_table(self.path, name)
        paths = self.files(name)
        if paths:
            return files_dataset(paths, self.path / name)
        known = schema if schema is not None else KNOWN_SCHEMAS.get(name)
        if known is None:
            msg = f"{self.path}: table {name!r} has no committed rows yet; {WRITTEN_BY[name]}"
            raise LakeError(msg)
        return ds.dataset(known.empty_table())

    def scan(self, name: str, *, schema: pa.Schema | None = None) -> pl.LazyFrame:
        """Committed rows of table ``name`` as a polars ``LazyFrame`` (filters and projections are
        pushed down to the Parquet files when collected)."""
        import polars as pl  # a declared dependency; imported here so that `import pickeval` stays cheap

        return pl.scan_pyarrow_dataset(self.dataset(name, schema=schema))

    def scene_images(self) -> SceneImageIndex:
        """Decoded scene images on demand (one read of the scenes table now, blobs when asked)."""
        scenes = self.table("scenes", columns=["scene_id", "source_id", "cell_id", "date"])
        files_of = {}
        for scene_id, source_id, cell, date in zip(
            *(scenes[c].to_pylist() for c in scenes.column_names), strict=True
        ):
            part = layout.Partition(cell, date)
            files_of[scene_id] = part.path(self.path, "scene_images") / layout.part_name(source_id)
        return SceneImageIndex(files_of)
