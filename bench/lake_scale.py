"""The measured figures behind docs/scale.md: bytes per pick, ingest seconds per source, and what a
Delta commit, checkpoint, snapshot open and vacuum cost on pickeval-written Parquet files.

    python bench/lake_scale.py                # one cell of 400 scenes, 40 Delta commits
    python bench/lake_scale.py --scenes 100 --commits 20
    python bench/lake_scale.py --log-only --live-files 20000 100000   # step 4 alone

1. Simulates one cell (``--scenes``), ingests it into a fresh lake on one worker (timed, in this
   process, after imports) and computes the expert features and the crops (timed).
2. Bytes per pick: every table's committed files over the picks of the lake (all attempts, and the
   executed ones: those with an outcome).
3. Delta: the ``picks`` files this ingest wrote are committed into a Delta table with ``deltalake``
   (delta-rs) as add actions, without rewriting them: one table creation, then ``--commits`` appends
   of one write-once copy of a part file each (what one source's commit to one table is), each on
   the table's latest snapshot. Each commit's wall time, and the load of the latest version before
   it; then a checkpoint, the open of the table's latest snapshot with and without it, and a vacuum
   dry run (the listing that vacuum does), each timed on this table of ``--commits`` files.

4. A Delta log of many live files, as a table of a fleet's lake has after months: one table of
   ``--live-files`` add actions (written in commits of 1,000; the data files themselves are absent:
   a checkpoint, a snapshot open and a vacuum's comparison read the log only). Its checkpoint, and
   the open of its snapshot with and without the checkpoint.

The figures are from this machine and the load average printed beside them; docs/scale.md says
which of its numbers come from here and which are arithmetic on them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
from deltalake import DeltaTable, Schema
from deltalake.transaction import AddAction, RemoveAction, create_table_with_add_actions

from pickeval.features import FeatureConfig, compute_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def timed(fn: object, *args: object, **kwargs: object) -> float:
    started = time.perf_counter()
    fn(*args, **kwargs)  # type: ignore[operator]
    return time.perf_counter() - started


def table_bytes(lake: Path) -> dict[str, int]:
    """Bytes of every table folder's Parquet files (committed or not: a fresh lake has no others)."""
    sizes: dict[str, int] = {}
    for folder in sorted(p for p in lake.iterdir() if p.is_dir() and not p.name.startswith(("_", "."))):
        sizes[folder.name] = sum(f.stat().st_size for f in folder.rglob("*.parquet"))
    return {name: size for name, size in sizes.items() if size}


def add_action(root: Path, file: Path) -> AddAction:
    """The Delta add action of one Parquet file below ``root``, with its row count as statistics."""
    rows = pq.ParquetFile(file).metadata.num_rows
    relative = file.relative_to(root)
    partitions = dict(part.split("=", 1) for part in relative.parts[:-1] if "=" in part)
    stat = file.stat()
    return AddAction(
        str(relative.as_posix()),
        stat.st_size,
        partitions,
        int(stat.st_mtime * 1000),
        True,
        json.dumps({"numRecords": rows}),
    )


def delta_figures(lake: Path, work: Path, commits: int) -> dict[str, float]:
    """Milliseconds of a Delta commit of pickeval's ``picks`` files, a checkpoint, a snapshot open
    with and without one, and a vacuum dry run, on a table of ``commits`` + 1 commits."""
    source = lake / "picks"
    files = sorted(source.rglob("*.parquet"))
    table = work / "delta-picks"
    shutil.copytree(source, table)
    first = sorted(table.rglob("*.parquet"))
    schema = pq.read_schema(first[0])
    partition_by = [part.split("=", 1)[0] for part in first[0].relative_to(table).parts[:-1]]
    arrow = schema
    for name in partition_by:  # the partition columns live in the paths, as in a hive layout
        if arrow.get_field_index(name) < 0:
            arrow = arrow.append(pa.field(name, pa.string()))
    create_table_with_add_actions(
        str(table), Schema.from_arrow(arrow), [add_action(table, f) for f in first], partition_by=partition_by
    )
    dt = DeltaTable(str(table))
    commit_ms: list[float] = []
    update_ms: list[float] = []
    template = first[0]
    for i in range(commits):
        copy = template.with_name(f"part-{i:05d}-{os.urandom(4).hex()}.parquet")  # write-once names
        shutil.copy2(template, copy)
        action = add_action(table, copy)
        # A driver commits on its latest snapshot: a table object left at an old version would make
        # delta-rs check the commit against every commit since, which is not what a commit costs.
        update_ms.append(1e3 * timed(dt.update_incremental))
        commit_ms.append(
            1e3 * timed(dt.create_write_transaction, [action], "append", arrow, partition_by=partition_by)
        )
    open_ms = 1e3 * min(timed(DeltaTable, str(table)) for _ in range(5))
    checkpoint_ms = 1e3 * timed(DeltaTable(str(table)).create_checkpoint)
    open_checkpointed_ms = 1e3 * min(timed(DeltaTable, str(table)) for _ in range(5))
    vacuum_ms = 1e3 * timed(
        DeltaTable(str(table)).vacuum, retention_hours=0, enforce_retention_duration=False
    )
    return {
        "files": float(len(files)),
        "commit_median_ms": statistics.median(commit_ms),
        "commit_p90_ms": sorted(commit_ms)[int(0.9 * (len(commit_ms) - 1))],
        "update_median_ms": statistics.median(update_ms),
        "open_ms": open_ms,
        "checkpoint_ms": checkpoint_ms,
        "open_checkpointed_ms": open_checkpointed_ms,
        "vacuum_dry_run_ms": vacuum_ms,
        "table_files": float(len(first) + commits),
    }


def log_figures(work: Path, live_files: int) -> dict[str, float]:
    """Milliseconds of a checkpoint and a snapshot open, on a log of ``live_files`` add actions."""
    table = work / f"delta-log-{live_files}"
    schema = pa.schema([pa.field("pick_id", pa.string()), pa.field("day", pa.string())])
    batch = 1_000

    def actions(start: int) -> list[AddAction]:
        count = min(batch, live_files - start)
        return [
            AddAction(f"day={(start + i) // 2400:05d}/part-{start + i:08d}.parquet", 50_000,
                      {"day": f"{(start + i) // 2400:05d}"}, 1_767_268_800_000, True, '{"numRecords": 100}')
            for i in range(count)
        ]  # fmt: skip

    create_table_with_add_actions(str(table), Schema.from_arrow(schema), actions(0), partition_by=["day"])
    dt = DeltaTable(str(table))
    for start in range(batch, live_files, batch):
        dt.update_incremental()  # commit on the latest snapshot, as a driver does
        appended: list[AddAction | RemoveAction] = list(actions(start))
        dt.create_write_transaction(appended, "append", schema, partition_by=["day"])
    commits = (live_files + batch - 1) // batch
    open_ms = 1e3 * min(timed(DeltaTable, str(table)) for _ in range(3))
    checkpoint_ms = 1e3 * timed(DeltaTable(str(table)).create_checkpoint)
    open_checkpointed_ms = 1e3 * min(timed(DeltaTable, str(table)) for _ in range(3))
    files_ms = 1e3 * timed(lambda: DeltaTable(str(table)).file_uris())
    checkpoint_bytes = sum(f.stat().st_size for f in (table / "_delta_log").glob("*.checkpoint*.parquet"))
    return {
        "commits": float(commits),
        "open_ms": open_ms,
        "checkpoint_ms": checkpoint_ms,
        "open_checkpointed_ms": open_checkpointed_ms,
        "file_list_ms": files_ms,
        "checkpoint_bytes": float(checkpoint_bytes),
    }


def print_log_figures(work: Path, sizes: list[int]) -> None:
    for live in sizes:
        f = log_figures(work, live)
        print(
            f"Delta log of {live:,} live files in {f['commits']:.0f} commits: checkpoint "
            f"{f['checkpoint_ms']:.0f} ms ({f['checkpoint_bytes'] / 1e6:.1f} MB); snapshot open "
            f"{f['open_ms']:.0f} ms from the JSON log, {f['open_checkpointed_ms']:.0f} ms from the "
            f"checkpoint; its file list {f['file_list_ms']:.0f} ms"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", type=int, default=400, help="scenes of the one simulated cell")
    parser.add_argument("--commits", type=int, default=40, help="Delta appends timed")
    parser.add_argument("--live-files", type=int, nargs="+", default=[20_000], help="add actions of step 4")
    parser.add_argument("--log-only", action="store_true", help="step 4 only")
    args = parser.parse_args()
    work = Path(tempfile.mkdtemp(prefix="pickeval-scale-"))
    try:
        if args.log_only:
            print(f"load average before: {load_average()}")
            print_log_figures(work, args.live_files)
            print(f"load average after: {load_average()}")
            return
        before = load_average()
        simulate(
            fleet_configs([load_cell_config("item-cell.toml")], cells=1), work / "logs", scenes=args.scenes
        )
        lake = work / "lake"
        ingest_s = timed(ingest, [work / "logs"], lake, options=IngestOptions(workers=1))
        features_s = timed(compute_features, lake, FeatureConfig(workers=1))
        picks = Lake(lake).table("picks", columns=["outcome"])
        executed = picks.num_rows - picks["outcome"].null_count
        scenes = Lake(lake).table("scenes", columns=["scene_id"]).num_rows
        sizes = table_bytes(lake)
        delta = delta_figures(lake, work, args.commits)
        print(f"one cell, {scenes} scenes, {picks.num_rows} picks ({executed} executed); load {before}")
        print(f"ingest, 1 worker: {ingest_s:.2f} s = {ingest_s / scenes * 1e3:.1f} ms per scene")
        print(
            f"features and crops, 1 worker: {features_s:.2f} s = "
            f"{features_s / max(executed, 1) * 1e3:.1f} ms per executed pick"
        )
        print(f"{'table':<16}{'bytes':>12}{'bytes/pick':>12}")
        for name, size in sizes.items():
            print(f"{name:<16}{size:>12,}{size / picks.num_rows:>12,.0f}")
        total = sum(sizes.values())
        print(
            f"{'all':<16}{total:>12,}{total / picks.num_rows:>12,.0f}"
            f"   ({total / max(executed, 1):,.0f} per executed pick)"
        )
        print(
            "Delta (deltalake), table picks: commit of one part file "
            f"{delta['commit_median_ms']:.1f} ms median (after {delta['update_median_ms']:.1f} ms to load "
            "the latest version), "
            f"{delta['commit_p90_ms']:.1f} ms p90 over {args.commits} appends; on {delta['table_files']:.0f} "
            f"files: open {delta['open_ms']:.1f} ms, checkpoint {delta['checkpoint_ms']:.1f} ms, open after "
            f"it {delta['open_checkpointed_ms']:.1f} ms, vacuum dry run {delta['vacuum_dry_run_ms']:.1f} ms"
        )
        print_log_figures(work, args.live_files)
        print(f"load average after: {load_average()}")
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
