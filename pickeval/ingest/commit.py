"""Committing one source's staged part files into the lake: one transaction per source.

Order of a commit, chosen so that an ingest killed at any point leaves a lake whose snapshot is whole,
which the next run completes and which never loses rows that were committed:

1. scenes and picks another committed source already holds are cut from the staged files and
   quarantined as ``duplicate_scene`` / ``duplicate_pick`` (the first committed source keeps them;
   an earlier version of the same path, which this source replaces, owns nothing here);
2. the staged files move into their table folders (`Transaction.move_in`: each file fsynced,
   renamed, its folder fsynced; their names carry the new source id, so the old version's files stay);
3. one lake transaction (`pickeval.lake.transaction`) adds them, removes the files of the earlier
   version of the same path, and records the source in the manifest (the earlier one superseded):
   one Delta commit per table, then the manifest's, the commit point.

A kill before the manifest's commit leaves files that no snapshot lists (and table commits that the
next transaction rolls back): readers, who read snapshots, see one whole version. A replaced
version's files stay on disk for older snapshots until ``pickeval lake vacuum``.

A damaged read (``partial``) of a path whose committed version holds more scenes does not replace it:
the good rows stay, and the damaged file is recorded as ``held`` (``--force`` replaces all the same).
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc

from pickeval._version import __version__
from pickeval.ingest import quarantine as q
from pickeval.ingest.parts import SourceParts
from pickeval.lake import storage
from pickeval.lake.layout import STAGING, Partition, part_name, source_of
from pickeval.lake.manifest import COMMITTED, FAILED, HELD, PARTIAL, Manifest, ManifestEntry
from pickeval.lake.reader import read_files
from pickeval.lake.snapshot import read_snapshot
from pickeval.lake.transaction import remove_temporaries, transaction
from pickeval.schemas.lake import TABLES, file_schema

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.ingest.results import SourceResult
    from pickeval.lake.snapshot import Snapshot
    from pickeval.lake.transaction import Transaction

APP_ID = "pickeval ingest"
"""The application id of an ingest's commits in the tables' Delta logs."""

_SCENE_TABLES = ("scenes", "scene_images", "segments", "candidates", "candidate_truth")
_PICK_TABLES = ("picks", "sim_truth")


class LakeCommitter:
    """Commits finished sources into ``lake`` and keeps its manifest; one per ingest run."""

    def __init__(self, lake: Path, manifest: Manifest | None = None, *, force: bool = False) -> None:
        self.lake = lake
        self._snapshot: Snapshot = read_snapshot(lake)
        self.manifest = manifest if manifest is not None else self._snapshot.manifest
        self.force = force
        self._scene_owner: dict[str, str] | None = None
        self._pick_owner: dict[str, str] | None = None
        self._committed_now: dict[str, str] = {}  # source id -> path, committed in this run
        # Committed part files per source id, from the snapshot's file lists once: a commit then
        # touches only its own files instead of listing every table again.
        self._files: dict[str, set[Path]] | None = None

    def _index(self) -> dict[str, set[Path]]:
        if self._files is None:
            self._files = {}
            for table in TABLES:
                for path in self._snapshot.files(table):
                    self._files.setdefault(source_of(path) or "", set()).add(path)
        return self._files

    def remove_leftovers(self) -> None:
        """Delete staging folders and half-written files. Part files that no snapshot lists (a killed
        run's) are left to ``pickeval lake vacuum``: only the Delta logs tell them from the files of
        older snapshots, and the next ingest of their source writes them again anyway."""
        if not storage.is_remote(self.lake):  # on S3 the staging folder is a temporary one of this run
            shutil.rmtree(self.lake / STAGING, ignore_errors=True)
        remove_temporaries(self.lake, TABLES)

    # --- ownership of scenes and picks, for de-duplication ------------------------------------------
    def _owners(self) -> tuple[dict[str, str], dict[str, str]]:
        if self._scene_owner is None or self._pick_owner is None:
            scenes = read_files(self._snapshot.files("scenes"), "scenes", columns=["scene_id", "source_id"])
            picks = read_files(self._snapshot.files("picks"), "picks", columns=["pick_id", "source_id"])
            self._scene_owner = dict(zip(*(scenes[c].to_pylist() for c in scenes.column_names), strict=True))
            self._pick_owner = dict(zip(*(picks[c].to_pylist() for c in picks.column_names), strict=True))
        return self._scene_owner, self._pick_owner

    def _forget(self, source_id: str) -> None:
        for owners in (self._scene_owner, self._pick_owner):
            if owners is not None:
                for key in [k for k, v in owners.items() if v == source_id]:
                    del owners[key]

    # --- commit -------------------------------------------------------------------------------------
    def commit(self, result: SourceResult) -> SourceResult:
        """Move a finished source into the lake and record it; returns the result as committed."""
        if result.status == FAILED:
            if result.source_id is not None:
                self._record(result)
            return result
        if (result.staging is None and not result.uploaded) or result.source_id is None:
            return result  # skipped: already in the lake
        sid, parts = result.source_id, SourceParts(self.lake, result)
        try:
            if sid in self._committed_now:
                parts.discard()
                message = f"same bytes as {self._committed_now[sid]}, ingested in this run"
                return replace(result, status="skipped", message=message, files=(), uploaded=())
            with transaction(self.lake, app_id=APP_ID) as tx:
                self._catch_up(tx.base)
                if not self.force and sid in self.manifest.committed_ids():
                    parts.discard()
                    message = "already in the lake: another run committed these bytes meanwhile"
                    return replace(result, status="skipped", message=message, files=(), uploaded=())
                earlier = [e for e in self.manifest.committed_at(result.name) if e.source_id != sid]
                held = self._held_back(result, earlier)
                if held is not None:
                    tx.manifest.record(self._entry(held))
                    result = held
                else:
                    result, targets = self._add_source(tx, result, parts, earlier)
            self._committed(tx.manifest, tx.snapshot)
            if result.status == HELD:
                parts.discard()
                return result
            index = self._index()
            for entry in earlier:
                index.pop(entry.source_id, None)
            index[sid] = set(targets)
        finally:
            parts.remove_staging()
        scene_owner, pick_owner = self._owners()
        scene_owner.update(dict.fromkeys(result.scene_ids, sid))
        pick_owner.update(dict.fromkeys(result.pick_ids, sid))
        self._committed_now[sid] = result.name
        return result

    def _catch_up(self, base: Snapshot) -> None:
        """Start from ``base`` when another run committed since this one's last commit (a lake on S3,
        where runs on many machines commit in turn): its sources, scenes and picks count."""
        if base.version == self._snapshot.version:
            return
        self._snapshot, self.manifest = base, base.manifest
        self._scene_owner = self._pick_owner = self._files = None

    def _add_source(
        self, tx: Transaction, result: SourceResult, parts: SourceParts, earlier: list[ManifestEntry]
    ) -> tuple[SourceResult, set[Path]]:
        """Add the files of ``result`` in ``tx``, remove the version it replaces, and record it;
        returns the result as committed and its files in the lake."""
        assert result.source_id is not None
        sid = result.source_id
        self._owners()  # loaded now, while the replaced version is still committed, then forgotten
        for entry in earlier:
            self._forget(entry.source_id)  # the replaced version owns no scene this one brings
        result = self._drop_duplicates(result, parts)
        targets = {parts.add_to(tx, relative) for relative in result.files}
        # the earlier version's files, and a forced re-ingest's that it no longer writes
        stale_own = self._index().get(sid, set()) - targets
        replaced = [p for e in earlier for p in self._index().get(e.source_id, set())]
        for path in sorted({*replaced, *stale_own}):
            tx.remove(path.relative_to(self.lake).parts[0], [path])
        for entry in earlier:
            tx.manifest.supersede(entry.source_id, by=sid)
        tx.manifest.record(self._entry(result))
        return result, targets

    def _held_back(self, result: SourceResult, earlier: list[ManifestEntry]) -> SourceResult | None:
        """``result`` as ``held`` when it is a damaged read with fewer scenes than the version it would
        replace (and not forced); None when it may replace it."""
        if self.force or result.status != PARTIAL or not earlier:
            return None
        before = max(int(e.counts.get("rows", {}).get("scenes", 0)) for e in earlier)
        now = int(result.counts.get("rows", {}).get("scenes", 0))
        if now >= before:
            return None
        message = (
            f"read with losses ({result.message or 'see quarantine'}): {now} scenes where the lake holds "
            f"{before} from an earlier version of this path; the earlier rows are kept. Restore the file, "
            "or run `pickeval ingest --force` to replace them with what can be read now"
        )
        return replace(result, status=HELD, message=message, files=(), scene_ids=(), pick_ids=())

    def _record(self, result: SourceResult) -> None:
        """Record a source that adds no files (failed, held back) in the manifest: its own commit."""
        with transaction(self.lake, app_id=APP_ID) as tx:
            tx.manifest.record(self._entry(result))
        self._committed(tx.manifest, tx.snapshot)

    def _committed(self, manifest: Manifest, snapshot: Snapshot | None) -> None:
        self.manifest = manifest
        if snapshot is not None:
            self._snapshot = snapshot

    @staticmethod
    def _entry(result: SourceResult) -> ManifestEntry:
        assert result.source_id is not None
        return ManifestEntry(
            source_id=result.source_id,
            path=result.name,
            size=result.size,
            reader=result.reader,
            status=result.status,
            counts=result.counts,
            message=result.message,
            pickeval_version=__version__,
        )

    def _drop_duplicates(self, result: SourceResult, parts: SourceParts) -> SourceResult:
        """Cut scenes and picks that another source holds from its files; quarantine them."""
        assert result.source_id is not None
        scene_owner, pick_owner = self._owners()
        sid = result.source_id
        dup_scenes = {s: scene_owner[s] for s in result.scene_ids if scene_owner.get(s, sid) != sid}
        dup_picks = {p: pick_owner[p] for p in result.pick_ids if pick_owner.get(p, sid) != sid}
        if not dup_scenes and not dup_picks:
            return result
        records: list[dict[str, Any]] = []
        files = list(result.files)
        rows = dict(result.counts.get("rows", {}))
        for relative in list(files):
            table = relative.parts[0]
            if table in _SCENE_TABLES and dup_scenes:
                key, dups = "scene_id", dup_scenes
            elif table in _PICK_TABLES and dup_picks:
                key, dups = "pick_id", dup_picks
            else:
                continue
            rows_of_file = parts.read(relative)
            drop = pc.is_in(rows_of_file[key], pa.array(sorted(dups), pa.string()))
            if table in ("scenes", "picks"):
                records += self._duplicate_records(result, relative, rows_of_file.filter(drop), dups)
            kept = rows_of_file.filter(pc.invert(drop))
            rows[table] = rows.get(table, 0) - (rows_of_file.num_rows - kept.num_rows)
            if kept.num_rows:
                parts.write(relative, kept.replace_schema_metadata(file_schema(table).metadata), table)
            else:
                parts.drop(relative)
                files.remove(relative)
        files = self._add_quarantine(result, parts, files, records)
        kinds = dict(result.counts.get("quarantine", {}))
        for record in records:
            kinds[record["kind"]] = kinds.get(record["kind"], 0) + 1
        rows["quarantine"] = rows.get("quarantine", 0) + len(records)
        counts = {**result.counts, "rows": rows, "quarantine": kinds}
        kept_scenes = tuple(s for s in result.scene_ids if s not in dup_scenes)
        kept_picks = tuple(p for p in result.pick_ids if p not in dup_picks)
        return replace(result, files=tuple(files), counts=counts, scene_ids=kept_scenes, pick_ids=kept_picks)

    def _duplicate_records(
        self, result: SourceResult, relative: Path, dropped: pa.Table, owners: dict[str, str]
    ) -> list[dict[str, Any]]:
        partition = Partition.of_file(relative)
        cell, date = partition.cell_id, partition.date
        out = []
        is_scene = relative.parts[0] == "scenes"
        # Only plain columns: nanosecond timestamps do not convert to Python without pandas.
        wanted = ["scene_id", "stamp_ns"] if is_scene else ["pick_id", "attempt_id"]
        for row in dropped.select(wanted).to_pylist():
            key = row["scene_id"] if is_scene else row["pick_id"]
            owner = owners[key]
            owner_path = self._committed_now.get(owner) or next(
                (e.path for e in self.manifest.entries if e.source_id == owner and e.status in COMMITTED), "?"
            )
            what = (
                f"scene {key} (stamp {row['stamp_ns']})"
                if is_scene
                else f"pick {key} (attempt {row['attempt_id']})"
            )
            record = q.QuarantineRecord(
                q.DUPLICATE_SCENE if is_scene else q.DUPLICATE_PICK,
                f"{what} of cell {cell} is already in the lake from {owner_path}; this copy is not ingested",
                stamp_ns=row["stamp_ns"] if is_scene else None,
            )
            assert result.source_id is not None
            quarantined = q.quarantine_row(
                record, source_id=result.source_id, source_path=result.name, cell_id=cell, fallback_date=date
            )
            out.append(quarantined)
        return out

    def _add_quarantine(
        self, result: SourceResult, parts: SourceParts, files: list[Path], records: list[dict[str, Any]]
    ) -> list[Path]:
        """Append quarantine rows to the source's quarantine files, one per partition."""
        assert result.source_id is not None
        schema = file_schema("quarantine")
        by_partition: dict[tuple[str, str], list[dict[str, Any]]] = {}
        for record in records:
            by_partition.setdefault((record["cell_id"], record["date"]), []).append(record)
        for (cell, date), rows in by_partition.items():
            relative = Partition(cell, date).folder("quarantine") / part_name(result.source_id)
            new = pa.Table.from_pylist(rows, schema=schema)
            if relative not in files:
                files.append(relative)
                table = new
            else:
                table = pa.concat_tables([parts.read(relative).cast(schema), new])
            parts.write(relative, table, "quarantine")
        return files
