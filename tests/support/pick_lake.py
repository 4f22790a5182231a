"""A hand-built lake of scenes and picks only, with several picks a scene where a test needs them.

The simulated lakes log one attempt per scene, so a test that picks of one scene never straddle
split roles cannot fail on them. Here each scene holds as many picks as asked, at a chosen capture
time and cell, written with the lake's own writer (`write_atomic`) and committed in one lake
transaction, one source per cell as the ingest would.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING

import pyarrow as pa

from pickeval.lake.layout import Partition, part_name
from pickeval.lake.manifest import Manifest, ManifestEntry
from pickeval.lake.parquet import table_layout, write_atomic
from pickeval.lake.transaction import transaction
from pickeval.schemas.lake import file_schema, pick_key, scene_key

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

DAY_NS = 86_400 * 1_000_000_000
START_NS = 1_772_409_600 * 1_000_000_000  # 2026-03-02T00:00Z


@dataclass(frozen=True)
class LoggedScene:
    cell_id: str
    stamp_ns: int
    picks: int = 1
    tote_id: str = "T0"
    outcome: int = 0

    @property
    def scene_id(self) -> str:
        return scene_key(self.cell_id, self.stamp_ns)


def _date(stamp_ns: int) -> str:
    return datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC).date().isoformat()


def write_pick_lake(root: Path, scenes: Sequence[LoggedScene], *, tag: str = "a") -> dict[str, str]:
    """Write ``scenes`` (and their picks) into the lake at ``root``; returns pick id -> scene id.

    Calling it again with another ``tag`` (hex digits) adds a source: picks that arrive later.
    """
    cells = sorted({s.cell_id for s in scenes})
    scene_of: dict[str, str] = {}
    root.mkdir(parents=True, exist_ok=True)
    manifest = Manifest.load(root)
    written: dict[str, list[Path]] = {}
    for c, cell in enumerate(cells):
        source = f"{tag}{c:x}"
        rows: dict[tuple[str, str], dict[str, list[dict[str, object]]]] = {}
        attempt = 0
        for s in (s for s in scenes if s.cell_id == cell):
            stamp = datetime.fromtimestamp(s.stamp_ns / 1e9, tz=UTC)
            tables = rows.setdefault((cell, _date(s.stamp_ns)), {"scenes": [], "picks": []})
            tables["scenes"].append(
                {"scene_id": s.scene_id, "stamp": stamp, "stamp_ns": s.stamp_ns, "source_id": source}
            )
            for k in range(s.picks):
                attempt += 1
                # Attempt ids stay unique across sources of the cell: the tag's digits lead.
                attempt_id = int(source, 16) * 1_000_000 + attempt
                pick_id = pick_key(cell, attempt_id)
                scene_of[pick_id] = s.scene_id
                tables["picks"].append(
                    {
                        "pick_id": pick_id,
                        "scene_id": s.scene_id,
                        "attempt_id": attempt_id,
                        "attempt_stamp": stamp,
                        "candidate_index": k,
                        "tote_id": s.tote_id,
                        "outcome": s.outcome,
                        "label": s.outcome == 0,
                        "source_id": source,
                    }
                )
        for (cell_id, date), tables in rows.items():
            for name, table_rows in tables.items():
                folder = root / Partition(cell_id, date).folder(name)
                table = pa.Table.from_pylist(table_rows, schema=file_schema(name))
                write_atomic(table, folder / part_name(source), table_layout(name))
                written.setdefault(name, []).append(folder / part_name(source))
        counts = {"rows": {"scenes": sum(len(t["scenes"]) for t in rows.values())}}
        manifest.record(ManifestEntry(source, f"{source}.mcap", 1, "mcap", "ok", counts))
    with transaction(root, app_id="tests pick lake") as tx:
        for name, files in written.items():
            tx.add(name, files)
        tx.manifest.entries = manifest.entries
    return scene_of
