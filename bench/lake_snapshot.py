"""A lake of many committed sources: what one commit costs, and how fast a snapshot opens.

    python bench/lake_snapshot.py                  # 1,000 sources of 6 tables each
    python bench/lake_snapshot.py --sources 200    # a quicker run

Each source is committed as an ingest commits it: one small part file per table (one row each, so
the figure is the commit's cost, not the writing of rows), added in one lake transaction with its
manifest row; every 10th source replaces an earlier one (removes and adds). Printed: the commit's
wall time per source (median and 90th percentile, over the last 100 sources and the first 100),
then the time to open the latest snapshot (the manifest's log from its last Delta checkpoint, and
its one file) in a fresh process state, and to list every table's files at that snapshot.
Goal: a snapshot of 1,000 sources opens in < 0.5 s.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import pyarrow as pa

from pickeval.lake import Lake
from pickeval.lake.layout import Partition, part_name
from pickeval.lake.manifest import ManifestEntry
from pickeval.lake.parquet import WriteLayout, write_atomic
from pickeval.lake.snapshot import read_snapshot
from pickeval.schemas.lake import with_format_version

if TYPE_CHECKING:
    from collections.abc import Callable

TABLES = ("scenes", "scene_images", "segments", "candidates", "picks", "sim_truth")
SCHEMA = with_format_version(
    pa.schema([pa.field("scene_id", pa.string()), pa.field("source_id", pa.string())])
)


def commit_source(
    lake: Lake, index: int, replaces: str | None, *, written: Callable[[], None] | None = None
) -> float:
    """Write and commit source ``index``'s files; the commit's wall seconds (``written`` is called
    once the files are written, just before the commit starts)."""
    source = f"{index:064x}"
    files = {}
    for table in TABLES:
        path = Partition(f"cell-{index % 10}", "2026-03-02").path(lake.path, table) / part_name(source)
        write_atomic(
            pa.table({"scene_id": [f"s{index}"], "source_id": [source]}, schema=SCHEMA), path, WriteLayout()
        )
        files[table] = path
    if written is not None:
        written()
    started = time.perf_counter()
    with lake.transaction(app_id="bench") as tx:
        for table, path in files.items():
            tx.add(table, [path])
            if replaces is not None:
                tx.remove(table, [p for p in tx.base.files(table) if p.name == part_name(replaces)])
        if replaces is not None:
            tx.manifest.supersede(replaces, by=source)
        tx.manifest.record(ManifestEntry(source, f"/logs/{index}.mcap", 1, "mcap", "ok"))
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sources", type=int, default=1000)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        lake = Lake(Path(tmp) / "lake", create=True)
        costs = []
        for i in range(args.sources):
            replaces = f"{i - 5:064x}" if i % 10 == 9 else None
            costs.append(commit_source(lake, i, replaces))
        ms = [c * 1000 for c in costs]
        first, last = ms[:100], ms[-100:]
        print(f"sources committed            {args.sources} ({len(TABLES)} tables, a transaction each)")
        print(f"commit ms per source, first  median {statistics.median(first):6.1f}  p90 {_p90(first):6.1f}")
        print(f"commit ms per source, last   median {statistics.median(last):6.1f}  p90 {_p90(last):6.1f}")
        opens, listings = [], []
        for _ in range(5):
            started = time.perf_counter()
            snapshot = read_snapshot(lake.path)
            opens.append(time.perf_counter() - started)
            started = time.perf_counter()
            files = sum(len(snapshot.files(t)) for t in TABLES)
            listings.append(time.perf_counter() - started)
        print(
            f"snapshot open (version {snapshot.version})  {min(opens) * 1000:6.1f} ms (best of 5; goal < 500)"
        )
        print(f"every table's files listed    {min(listings) * 1000:6.1f} ms ({files} files)")


def _p90(values: list[float]) -> float:
    return sorted(values)[int(len(values) * 0.9)]


if __name__ == "__main__":
    main()
