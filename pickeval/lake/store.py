"""`Lake`: one object for a lake folder, the way every layer reads and writes it.

>>> lake = Lake("demo-out/lake")
>>> picks = lake.table("picks", columns=["pick_id", "label"])   # committed rows only
>>> lake.partitions("picks")
[Partition(cell_id='item-cell-1', date='2026-03-02'), ...]
>>> lake.scan("picks").group_by("cell_id").agg(pl.col("label").mean()).collect()  # polars, lazily
>>> with lake.lock("pickeval features"), lake.transaction(app_id="pickeval features") as tx:
...     tx.add("features", files)                              # one writer at a time, one commit

Every read goes through one snapshot (`pickeval.lake.snapshot`): the latest, re-read whenever a commit
happened, so a long-lived `Lake` sees later commits; or the one of ``as_of`` (time travel).
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow.dataset as ds

from pickeval.errors import ConfigError, LakeError
from pickeval.lake import layout, storage
from pickeval.lake.dataset import files_dataset
from pickeval.lake.images import SceneImageIndex
from pickeval.lake.lock import lake_lock
from pickeval.lake.reader import read_files
from pickeval.lake.snapshot import MANIFEST_TABLE, Snapshot, manifest_log_stamp, read_snapshot
from pickeval.lake.transaction import transaction
from pickeval.schemas.lake import TABLES
from pickeval.schemas.results import RESULT_TABLES

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Iterator, Sequence

    import polars as pl
    import pyarrow as pa
    import pyarrow.compute as pc

    from pickeval.lake.layout import Partition
    from pickeval.lake.manifest import Manifest
    from pickeval.lake.transaction import Transaction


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
    """Whether ``path`` holds a lake: its manifest (of this or an older format), or at least one of its
    table folders."""
    return (
        storage.is_dir(path / MANIFEST_TABLE)
        or storage.is_file(path / layout.MANIFEST_FILE)
        or any(storage.is_dir(path / name) for name in LAKE_FOLDERS)
    )


class Lake:
    """A lake folder (see `pickeval.lake`), on local disk or S3 (``"s3://bucket/prefix"``, see
    `pickeval.lake.storage`); `Lake.open` for a folder that must already be a lake."""

    def __init__(self, path: Path | str, *, create: bool = False, as_of: int | None = None) -> None:
        self.path = Path(path)
        self.as_of = as_of
        self._snapshot: Snapshot | None = None
        self._stamp: int | None = None
        if storage.is_remote(self.path):  # a prefix: nothing to create, nothing to tell a folder by
            # S3 lets a prefix share its name with an object: a writer given an object's key (a
            # mistyped --lake) would start a lake under it, so it is refused as a file on disk is.
            if create and storage.is_file(self.path):
                msg = (
                    f"{storage.uri(self.path)}: is an object, not a lake prefix; pass the prefix that "
                    "`pickeval ingest` wrote (or a new one)"
                )
                raise NotALakeError(msg)
            if as_of is not None:
                self._snapshot = read_snapshot(self.path, as_of)
            return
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
        if as_of is not None:
            self._snapshot = read_snapshot(self.path, as_of)

    @classmethod
    def open(cls, path: Path | str, *, origin: str = "", as_of: int | None = None) -> Lake:
        """The lake at ``path``, refused with `NotALakeError` when the folder is missing, a file, or
        not a lake (an empty or unrelated folder would otherwise read as a lake without rows).

        ``origin`` (e.g. ``"--lake"``) names where the path came from, first in the message.
        """
        folder = Path(path)
        shown = storage.uri(folder)
        where = f"{origin} {shown}" if origin else shown
        fix = f"give the folder `pickeval ingest` wrote, or make one: `pickeval ingest LOGS --lake {shown}`"
        if storage.is_remote(folder):
            if is_lake(folder):
                return cls(folder, as_of=as_of)
            msg = f"{where}: no lake under this prefix (no {MANIFEST_TABLE}/, no table such as picks/); {fix}"
        elif not folder.exists():
            msg = f"{where}: no such lake folder; {fix}"
        elif not folder.is_dir():
            msg = f"{where}: is a file, not a lake folder; {fix}"
        elif not is_lake(folder):
            msg = f"{where}: not a lake (no {MANIFEST_TABLE}/ and no table folder such as picks/); {fix}"
        else:
            return cls(folder, as_of=as_of)
        raise NotALakeError(msg)

    def __repr__(self) -> str:
        return f"Lake({storage.uri(self.path)!r})"

    # --- the commit record ----------------------------------------------------------------------------
    def snapshot(self) -> Snapshot:
        """The snapshot every read of this `Lake` goes through: ``as_of``'s, or the latest (re-read
        when a commit happened since)."""
        if self.as_of is not None and self._snapshot is not None:
            return self._snapshot
        stamp = manifest_log_stamp(self.path)
        if self._snapshot is None or stamp != self._stamp:
            self._snapshot = read_snapshot(self.path)
            self._stamp = stamp
        return self._snapshot

    @property
    def version(self) -> int | None:
        """The version (of the manifest) that this lake's reads see; None before the first commit."""
        return self.snapshot().version

    @property
    def manifest(self) -> Manifest:
        """The manifest of the snapshot read."""
        return self.snapshot().manifest

    def committed_sources(self) -> set[str]:
        return self.manifest.committed_ids()

    @contextlib.contextmanager
    def transaction(self, *, app_id: str) -> Iterator[Transaction]:
        """A transaction on the latest snapshot (`pickeval.lake.transaction`); hold `lock` around it."""
        if self.as_of is not None:
            msg = f"{self.path}: a lake read as of version {self.as_of} is read-only; open it without as_of"
            raise LakeError(msg)
        with transaction(self.path, app_id=app_id) as tx:
            yield tx
        self._snapshot = None

    def lock(self, purpose: str) -> contextlib.AbstractContextManager[None]:
        """The lake's writer lock (`LakeLockedError` when another run holds it)."""
        return lake_lock(self.path, purpose)

    def commit_files(self, files: Sequence[Path], *, app_id: str) -> None:
        """Commit finished files (each inside its table's folder, e.g. written by workers with
        `write_new_file`) in one transaction; hold `lock` around it."""
        with self.transaction(app_id=app_id) as tx:
            for path in files:
                tx.add(path.relative_to(self.path).parts[0], [path])

    # --- reading ----------------------------------------------------------------------------------------
    def partitions(self, table: str) -> list[Partition]:
        """The partitions that hold committed files of ``table``, sorted."""
        root = self.path / table
        return sorted({layout.Partition.of_file(p.relative_to(root)) for p in self.snapshot().files(table)})

    def files(self, table: str, *, partitions: Collection[Partition] | None = None) -> list[Path]:
        """The committed data files of ``table`` (in ``partitions`` only, when given)."""
        files = self.snapshot().files(table)
        if partitions is None:
            return list(files)
        root = self.path / table
        wanted = set(partitions)
        return [p for p in files if layout.Partition.of_file(p.relative_to(root)) in wanted]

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
            if name in RESULT_TABLES and not self.snapshot().has_table(name):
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
        root = self.path / "scene_images"
        image_file = {  # (partition, source) -> the committed file (its name is the ingest's to choose)
            (layout.Partition.of_file(p.relative_to(root)), layout.source_of(p)): p
            for p in self.files("scene_images")
        }
        files_of = {}
        for scene_id, source_id, cell, date in zip(
            *(scenes[c].to_pylist() for c in scenes.column_names), strict=True
        ):
            part = layout.Partition(cell, date)
            found = image_file.get((part, source_id))
            files_of[scene_id] = found or part.path(self.path, "scene_images") / layout.part_name(source_id)
        return SceneImageIndex(files_of)
