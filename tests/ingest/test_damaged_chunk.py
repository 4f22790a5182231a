"""A log with one damaged chunk in its middle -> ingest: what the other chunks hold reaches the lake,
the damaged chunk is quarantined with its byte offset, and re-ingesting neither loses nor duplicates."""

from __future__ import annotations

import shutil
from typing import TYPE_CHECKING

import pyarrow as pa

from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.lake.manifest import Manifest
from pickeval.sim import load_cell_config, simulate
from tests.logs.hostile import mcap_chunks, put

if TYPE_CHECKING:
    from pathlib import Path

SCENES = 24


def _damage_a_middle_chunk(storage: Path) -> int:
    """Overwrite the compressed records of the middle chunk with noise; returns its byte offset."""
    chunks = mcap_chunks(storage)
    assert len(chunks) >= 5, "the log needs several chunks for one to be in its middle"
    chunk = chunks[len(chunks) // 2]
    with storage.open("r+b") as f:
        f.seek(chunk.data_at)
        f.write(bytes((i * 37 + 11) % 251 for i in range(chunk.data_length)))
    put(storage, chunk.crc_at, "<I", 0)  # no CRC: the damage must be found by decompressing
    return chunk.offset


def _ingest(logs: Path, lake: Path, *, force: bool = False) -> list[str]:
    report = ingest([logs], lake, options=IngestOptions(force=force))
    return [r.status for r in report.results]


def _rows(lake: Lake, table: str, key: str) -> dict[str, dict[str, object]]:
    """Rows by key, without the source id (the bytes differ); ns timestamps as integers (Python's
    datetime holds only microseconds)."""
    data = lake.table(table).drop_columns(["source_id"])
    for i, column in enumerate(data.schema):
        if pa.types.is_timestamp(column.type):
            data = data.set_column(i, column.name, data.column(i).cast(pa.int64()))
    return {row[key]: row for row in data.to_pylist()}


def test_a_damaged_chunk_is_quarantined_and_the_rest_ingested(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    simulate([load_cell_config("item-cell.toml")], logs, scenes=SCENES)
    (storage,) = logs.rglob("*.mcap")
    intact = tmp_path / "intact" / storage.relative_to(logs)
    intact.parent.mkdir(parents=True)
    shutil.copytree(storage.parent, intact.parent, dirs_exist_ok=True)
    offset = _damage_a_middle_chunk(storage)

    assert _ingest(tmp_path / "intact", tmp_path / "lake-intact") == ["ok"]
    assert _ingest(logs, tmp_path / "lake") == ["partial"]
    full, lake = Lake(tmp_path / "lake-intact"), Lake(tmp_path / "lake")
    scenes, every_scene = _rows(lake, "scenes", "scene_id"), _rows(full, "scenes", "scene_id")
    assert set(scenes) <= set(every_scene)  # none invented
    assert len(scenes) >= SCENES // 2
    for scene_id, row in scenes.items():  # each value as logged, or unknown / absent where it was lost
        logged = every_scene[scene_id]
        lost = {c for c, v in row.items() if v != logged[c]}
        assert all(row[c] is None or (c.startswith("has_") and row[c] is False) for c in lost), row
    picks, every_pick = _rows(lake, "picks", "pick_id"), _rows(full, "picks", "pick_id")
    assert {p["scene_id"] for p in picks.values()} <= set(scenes)  # no pick without its scene
    assert all(picks[p] == every_pick[p] for p in picks)
    assert len(scenes) + len(picks) < len(every_scene) + len(every_pick)  # the chunk's part is gone

    quarantine = lake.table("quarantine").to_pylist()
    damaged = [q for q in quarantine if q["kind"] == "unreadable_chunk"]
    assert [q["offset"] for q in damaged] == [offset]
    assert str(offset) in str(damaged[0]["reason"])
    entry = Manifest.load(lake.path).entries[0]
    assert (entry.status, entry.counts["rows"]["scenes"]) == ("partial", len(scenes))

    # Known bytes: nothing to do. Forced: the same rows again, not twice.
    assert _ingest(logs, lake.path) == ["skipped"]
    assert _ingest(logs, lake.path, force=True) == ["partial"]
    assert _rows(lake, "scenes", "scene_id").keys() == scenes.keys()
    assert lake.table("picks").num_rows == len(picks)
    again = [q for q in lake.table("quarantine").to_pylist() if q["kind"] == "unreadable_chunk"]
    assert len(again) == 1
