"""``pickeval lake migrate``: a lake of format 4 becomes one of format 5 without rewriting a data file.

Format 4's commit record is ``manifest.parquet``: an ingest part file (``part-<source_id>.parquet``)
is committed when the manifest lists its source as committed, and every file of the feature and
result tables is committed. Migration commits exactly those files into new Delta logs, in one lake
transaction with the old manifest's rows as the new manifest, then moves ``manifest.parquet`` aside
to ``_format4-manifest.parquet`` (kept: nothing is deleted). A kill before the transaction leaves the
format-4 lake as it was; a kill after it leaves a format-5 lake with the old file beside it, which
nothing reads. Files of uncommitted sources (leftovers of a killed format-4 ingest) are not
committed: ``pickeval lake vacuum`` removes them. A lake on S3 is of format 5 from its first commit
(format 4 was local only): its migration is a no-op, and a copy of a format-4 lake on S3 is refused
with the way (migrate on disk, then copy).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from pickeval.errors import LakeError
from pickeval.lake import delta, layout, storage
from pickeval.lake.manifest import Manifest
from pickeval.lake.parquet import read_file
from pickeval.lake.snapshot import MANIFEST_TABLE
from pickeval.lake.transaction import transaction
from pickeval.schemas.lake import TABLES, file_schema

if TYPE_CHECKING:
    from pathlib import Path

__all__ = ["FORMAT4_MANIFEST", "MigrationReport", "migrate_lake"]

FORMAT4_MANIFEST = "_format4-manifest.parquet"
"""Where the format-4 manifest is kept after a migration (hidden from readers by its underscore)."""


@dataclass
class MigrationReport:
    already: bool = False  # the lake was of format 5 already: nothing done
    sources: int = 0  # manifest rows carried over
    files: dict[str, int] = field(default_factory=dict)  # table -> files committed
    left_out: int = 0  # part files of uncommitted sources, left to vacuum


def _table_folders(lake: Path) -> list[str]:
    """Every table folder of a format-4 lake (hidden ones, staging and damaged files aside)."""
    return sorted(
        p.name
        for p in lake.iterdir()
        if p.is_dir() and not p.name.startswith((".", "_")) and p.name != MANIFEST_TABLE
    )


def migrate_lake(lake: Path) -> MigrationReport:
    """Convert the format-4 lake at ``lake`` in place (see the module docstring); call with the lake's
    lock held."""
    report = MigrationReport()
    old = lake / layout.MANIFEST_FILE
    if delta.has_log(lake / MANIFEST_TABLE):
        report.already = True
        return report
    if storage.is_remote(lake):
        # Format 4 predates lakes on S3: pickeval wrote it on local disk only (a copy is the one way
        # onto S3), so it is migrated where it was written.
        shown = storage.uri(lake)
        msg = (
            f"--lake {shown}: no lake of format 5 here, and lakes of format 4 were written on local disk "
            f"only; migrate the local lake (`pickeval lake migrate --lake LOCAL`), then copy it "
            f"(`aws s3 sync LOCAL {shown}`)"
        )
        raise storage.LocalOnlyError(msg)
    if not old.is_file():
        msg = f"{lake}: no {layout.MANIFEST_FILE} to migrate; give a lake that pickeval ingest wrote"
        raise LakeError(msg)
    manifest = Manifest.from_table(read_file(old))
    committed = manifest.committed_ids()
    with transaction(lake, app_id="pickeval lake migrate", migrating=True) as tx:
        for table in _table_folders(lake):
            files = layout.table_files(lake, table)
            # an ingest's part file is committed when its source is; features and results were
            # moved into place whole: every file of theirs is committed
            kept = [p for p in files if layout.source_of(p) in committed] if table in TABLES else files
            report.left_out += len(files) - len(kept)
            if kept:
                tx.add(table, kept, schema=file_schema(table) if table in TABLES else None)
                report.files[table] = len(kept)
        tx.manifest.entries = list(manifest.entries)
        report.sources = len(manifest.entries)
    old.replace(lake / FORMAT4_MANIFEST)
    return report
