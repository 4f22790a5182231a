"""Committing one source's staged part files into the lake.

Order of a commit, chosen so that an ingest killed at any point leaves a lake the next run completes
and never loses rows that were committed:

1. scenes and picks another committed source already holds are cut from the staged files and
   quarantined as ``duplicate_scene`` / ``duplicate_pick`` (the first committed source keeps them;
   an earlier version of the same path, which this source replaces, owns nothing here);
2. the staged files move into place with `commit_rename` (each file fsynced, renamed, its folder
   fsynced: it appears whole or not at all, and stays after a power cut; their names carry the new
   source id, so the old version's files stay untouched);
3. the manifest is written, atomically and durably, with the new source committed and the earlier
   version of its path superseded: this one rename is the commit point, and it reaches the disk only
   after every file it lists did;
4. the superseded version's files are deleted.

A kill before 3 leaves the new files as leftovers of a source the manifest does not list; a kill after
3 leaves the old files as leftovers of a superseded source. Either way readers, who follow the
manifest, see one whole version, and `remove_leftovers` deletes the other before the next run.

A damaged read (``partial``) of a path whose committed version holds more scenes does not replace it:
the good rows stay, and the damaged file is recorded as ``held`` (``--force`` replaces all the same).
"""

from __future__ import annotations

import contextlib
import shutil
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc

from pickeval._version import __version__
from pickeval.ingest import quarantine as q
from pickeval.lake.durable import commit_rename, make_folder
from pickeval.lake.layout import STAGING, Partition, part_files, part_name, source_of, staged
from pickeval.lake.manifest import COMMITTED, FAILED, HELD, PARTIAL, ManifestEntry
from pickeval.lake.parquet import read_file, table_layout, write_atomic
from pickeval.lake.reader import committed_files, read_files
from pickeval.schemas.lake import TABLES, file_schema

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.ingest.results import SourceResult
    from pickeval.lake.manifest import Manifest

_SCENE_TABLES = ("scenes", "scene_images", "segments", "candidates", "candidate_truth")
_PICK_TABLES = ("picks", "sim_truth")


class LakeCommitter:
    """Commits finished sources into ``lake`` and keeps its manifest; one per ingest run."""

    def __init__(self, lake: Path, manifest: Manifest, *, force: bool = False) -> None:
        self.lake = lake
        self.manifest = manifest
        self.force = force
        self._scene_owner: dict[str, str] | None = None
        self._pick_owner: dict[str, str] | None = None
        self._committed_now: dict[str, str] = {}  # source id -> path, committed in this run
        # Part files per source id, from one walk of the lake: a commit then touches only its own
        # files instead of walking every partition of every table again.
        self._files: dict[str, set[Path]] | None = None

    def _index(self) -> dict[str, set[Path]]:
        if self._files is None:
            self._files = {}
            for table in TABLES:
                for path in part_files(self.lake, table):
                    self._files.setdefault(source_of(path) or "", set()).add(path)
        return self._files

    def remove_leftovers(self) -> None:
        """Delete staging folders and part files of sources the manifest does not list as ingested."""
        shutil.rmtree(self.lake / STAGING, ignore_errors=True)
        committed = self.manifest.committed_ids()
        index = self._index()
        for source_id in [s for s in index if s not in committed]:
            for path in index.pop(source_id):
                path.unlink()
        for table in TABLES:
            for tmp in (self.lake / table).glob("cell_id=*/date=*/.part-*.tmp"):
                tmp.unlink()
            for folder in sorted((self.lake / table).glob("cell_id=*/date=*"), reverse=True):
                with contextlib.suppress(OSError):  # only empty partition folders go
                    folder.rmdir()

    # --- ownership of scenes and picks, for de-duplication ------------------------------------------
    def _owners(self) -> tuple[dict[str, str], dict[str, str]]:
        if self._scene_owner is None or self._pick_owner is None:
            committed = self.manifest.committed_ids()
            scenes = read_files(
                committed_files(self.lake, "scenes", committed), "scenes", columns=["scene_id", "source_id"]
            )
            picks = read_files(
                committed_files(self.lake, "picks", committed), "picks", columns=["pick_id", "source_id"]
            )
            self._scene_owner = dict(zip(*(scenes[c].to_pylist() for c in scenes.column_names), strict=True))
            self._pick_owner = dict(zip(*(picks[c].to_pylist() for c in picks.column_names), strict=True))
        return self._scene_owner, self._pick_owner

    def _forget(self, source_id: str) -> None:
        for owners in (self._scene_owner, self._pick_owner):
            if owners is not None:
                for key in [k for k, v in owners.items() if v == source_id]:
                    del owners[key]

    def _delete_source(self, source_id: str) -> None:
        for path in self._index().pop(source_id, set()):
            path.unlink(missing_ok=True)

    # --- commit -------------------------------------------------------------------------------------
    def commit(self, result: SourceResult) -> SourceResult:
        """Move a finished source into the lake and record it; returns the result as committed."""
        if result.status == FAILED:
            if result.source_id is not None:
                self._record(result)
            return result
        if result.staging is None or result.source_id is None:
            return result  # skipped: already in the lake
        sid, staging = result.source_id, result.staging
        try:
            if sid in self._committed_now:
                message = f"same bytes as {self._committed_now[sid]}, ingested in this run"
                return replace(result, status="skipped", message=message, files=())
            earlier = [e for e in self.manifest.committed_at(result.name) if e.source_id != sid]
            held = self._held_back(result, earlier)
            if held is not None:
                self._record(held)
                return held
            self._owners()  # loaded now, while the replaced version is still committed, then forgotten
            for entry in earlier:
                self._forget(entry.source_id)  # the replaced version owns no scene this one brings
            result = self._drop_duplicates(result)
            stale_own = self._index().get(sid, set()) - {self.lake / f for f in result.files}
            for relative in result.files:
                target = self.lake / relative
                make_folder(target.parent)
                commit_rename(staged(staging, relative), target)
                self._index().setdefault(sid, set()).add(target)
            for entry in earlier:
                self.manifest.supersede(entry.source_id, by=sid)
            self._record(result)  # the commit point
            for entry in earlier:
                self._delete_source(entry.source_id)
            for path in stale_own:  # a forced re-ingest that no longer writes some partition
                path.unlink(missing_ok=True)
                self._index()[sid].discard(path)
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        scene_owner, pick_owner = self._owners()
        scene_owner.update(dict.fromkeys(result.scene_ids, sid))
        pick_owner.update(dict.fromkeys(result.pick_ids, sid))
        self._committed_now[sid] = result.name
        return result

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
        assert result.source_id is not None
        entry = ManifestEntry(
            source_id=result.source_id,
            path=result.name,
            size=result.size,
            reader=result.reader,
            status=result.status,
            counts=result.counts,
            message=result.message,
            pickeval_version=__version__,
        )
        self.manifest.record(entry)
        self.manifest.save(self.lake)

    def _drop_duplicates(self, result: SourceResult) -> SourceResult:
        """Cut scenes and picks that another source holds from the staged files; quarantine them."""
        assert result.staging is not None and result.source_id is not None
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
            path = staged(result.staging, relative)
            if table in _SCENE_TABLES and dup_scenes:
                key, dups = "scene_id", dup_scenes
            elif table in _PICK_TABLES and dup_picks:
                key, dups = "pick_id", dup_picks
            else:
                continue
            rows_of_file = read_file(path)
            drop = pc.is_in(rows_of_file[key], pa.array(sorted(dups), pa.string()))
            if table in ("scenes", "picks"):
                records += self._duplicate_records(result, relative, rows_of_file.filter(drop), dups)
            kept = rows_of_file.filter(pc.invert(drop))
            rows[table] = rows.get(table, 0) - (rows_of_file.num_rows - kept.num_rows)
            if kept.num_rows:
                write_atomic(
                    kept.replace_schema_metadata(file_schema(table).metadata), path, table_layout(table)
                )
            else:
                path.unlink()
                files.remove(relative)
        files = self._add_quarantine(result, files, records)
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
        self, result: SourceResult, files: list[Path], records: list[dict[str, Any]]
    ) -> list[Path]:
        """Append quarantine rows to the staged quarantine files, one per partition."""
        assert result.staging is not None and result.source_id is not None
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
                table = pa.concat_tables([read_file(staged(result.staging, relative)).cast(schema), new])
            write_atomic(table, staged(result.staging, relative), table_layout("quarantine"))
        return files
