"""Throughput of ``pickeval features``: picks/s for expert features and for crops, 1 and 2 workers.

Builds a lake of cluttered synthetic scenes (612 x 512, 8..16 boxes dropped on a tote floor, depth noise
and holes; images encoded and written as the ingest writes them), then times ``compute_features`` end to
end (planning, reading, decoding, computing, writing):

1. features only (``compute_crops = False``);
2. crops at 96 px on the lake of step 1 (features up to date, so only crops are computed);
3. crops at 224 px likewise;
4. features and crops (96, then 224) in one run, decoding each scene once.

Each step runs ``--repeat`` times from an empty ``features`` and ``crops`` table and the fastest run
counts (the machine may be shared). The lakes are built in a child process, so the timed process is
as small as a ``pickeval features`` process: building 500 scenes in it left it 1.2 GB resident, and
forking the two workers from that took 40 ms against 10 ms from a fresh process, 3% of a 2-worker
run that a user never pays. CPU seconds (this process and its workers) are counted beside the wall
time: 2w CPU / 1w CPU above 1 is work the second process slows down (shared caches and memory), not
the executor. Each round also times two CPU-bound processes against one, so the
2w/1w column can be read against what this machine gives two processes at the time; the load average
before and after the rounds says whether it was shared.
Run: ``python bench/features_throughput.py [--scenes 1500]`` (the default; at 500 a run lasts about a
second, and its serial planning and per-task file costs are a few percent of it).

Before/after: ``--save before.json`` on the old code, then ``--against before.json`` on the new one
(same machine, same ``--scenes``) adds the ratios new/old to the table. Run them back to back: a shared
machine's speed drifts.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import tempfile
import time
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from _machine import cpu_seconds, spin, spin_times, two_process_ratio

from pickeval.features import FeatureConfig, compute_features
from pickeval.schemas.images import AUTO, codecs_label, encode_image, scene_codecs
from pickeval.schemas.lake import file_schema, pick_key, scene_key

WIDTH, HEIGHT = 612, 512
FX = FY = 560.0
FLOOR_MM = 1100
CELL = "cell-bench"
DATE = "2026-03-02"
CUP_X = [0.025, 0.025, -0.025, -0.025, 0.0]
CUP_Y = [0.02, -0.02, 0.02, -0.02, 0.0]
IMAGE_BLOBS = ("rgb", "depth", "instances")


def _scene(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[int, int]]]:
    depth = np.full((HEIGHT, WIDTH), FLOOR_MM, np.float32)
    depth[:20], depth[-20:], depth[:, :20], depth[:, -20:] = 850, 850, 850, 850  # tote rim
    instances = np.zeros((HEIGHT, WIDTH), np.uint16)
    rgb = np.full((HEIGHT, WIDTH, 3), 70, np.uint8)
    segments = []
    for instance_id in range(1, int(rng.integers(8, 17)) + 1):
        w, h = (int(x) for x in rng.integers(40, 160, size=2))
        u0, v0 = int(rng.integers(25, WIDTH - 25 - w)), int(rng.integers(25, HEIGHT - 25 - h))
        under = depth[v0 : v0 + h, u0 : u0 + w]
        top = float(under.min()) - float(rng.uniform(20, 120))  # rests on what lies below
        tilt_u, tilt_v = rng.normal(0.0, 0.15, size=2)
        uu, vv = np.meshgrid(np.arange(w), np.arange(h))
        depth[v0 : v0 + h, u0 : u0 + w] = top + tilt_u * (uu - w / 2) + tilt_v * (vv - h / 2)
        instances[v0 : v0 + h, u0 : u0 + w] = instance_id
        rgb[v0 : v0 + h, u0 : u0 + w] = rng.integers(0, 255, size=3)
        segments.append((instance_id, int(rng.integers(0, 9))))
    depth += rng.normal(0.0, 0.8, size=depth.shape).astype(np.float32)
    depth_mm = np.clip(depth, 0, 65535).astype(np.uint16)
    edges = np.zeros_like(instances, bool)
    edges[:, 1:] |= instances[:, 1:] != instances[:, :-1]
    depth_mm[edges & (rng.random(edges.shape) < 0.5)] = 0  # holes at edges
    rgb = np.clip(rgb.astype(np.int16) + rng.integers(-12, 12, size=rgb.shape), 0, 255).astype(np.uint8)
    return rgb, depth_mm, instances, segments


def build_lake(root: Path, scenes: int, *, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    codecs = scene_codecs(AUTO)  # as the ingest encodes them by default: lz4 depth, zstd1 colour and ids
    rows: dict[str, list[dict[str, object]]] = {"scenes": [], "scene_images": [], "segments": [], "picks": []}
    for i in range(scenes):
        rgb, depth, instances, segments = _scene(rng)
        stamp_ns = 1_772_400_000_000_000_000 + i * 10**9
        scene_id = scene_key(CELL, stamp_ns)
        common = {"scene_id": scene_id, "width": WIDTH, "height": HEIGHT}
        rows["scenes"].append(
            {
                **common,
                "stamp": datetime.fromtimestamp(stamp_ns / 1e9, tz=UTC),
                "stamp_ns": stamp_ns,
                "source_id": "bench",
                "fx": FX,
                "fy": FY,
                "cx": WIDTH / 2,
                "cy": HEIGHT / 2,
            }
        )
        rows["scene_images"].append(
            {
                **common,
                "codec": codecs_label(codecs),
                **{
                    name: encode_image(image, codec=codecs[name])
                    for name, image in (("rgb", rgb), ("depth", depth), ("instances", instances))
                },
            }
        )
        rows["segments"] += [
            {"scene_id": scene_id, "instance_id": k, "semantic_class": c, "confidence": 0.9}
            for k, c in segments
        ]
        visible = [k for k, _ in segments if np.any(instances == k)]
        target = int(rng.choice(visible))
        vs, us = np.nonzero(instances == target)
        j = int(rng.integers(0, len(us)))
        z = float(depth[vs[j], us[j]] or FLOOR_MM) / 1000.0
        rows["picks"].append(
            {
                "pick_id": pick_key(CELL, i),
                "scene_id": scene_id,
                "attempt_id": i,
                "source_id": "bench",
                "candidate_index": 0,
                "target_instance_id": target,
                "pixel_u": float(us[j]),
                "pixel_v": float(vs[j]),
                "z": z,
                "approach_x": 0.0,
                "approach_y": 0.0,
                "approach_z": 1.0,
                "wrist_rotation": float(rng.uniform(-np.pi, np.pi)),
                "cup_mask": (mask := int(rng.integers(1, 32))),
                "cup_count": mask.bit_count(),  # as the ingest writes it: the activated cups
                "score": float(rng.random()),
                "cup_x": CUP_X,
                "cup_y": CUP_Y,
                "cup_radius": 0.01,
            }
        )
    for table, data in rows.items():
        folder = root / table / f"cell_id={CELL}" / f"date={DATE}"
        folder.mkdir(parents=True, exist_ok=True)
        out = pa.Table.from_pylist(data, schema=file_schema(table))
        if table == "scene_images":
            # As the ingest writes it: 8 scenes per row group, blobs neither compressed again nor
            # dictionary-encoded, no statistics of blobs.
            pq.write_table(
                out,
                folder / "part-bench.parquet",
                row_group_size=8,
                compression={"scene_id": "zstd", "codec": "zstd", **dict.fromkeys(IMAGE_BLOBS, "none")},
                use_dictionary=["scene_id", "codec"],
                write_statistics=["scene_id", "width", "height"],
            )
        else:
            pq.write_table(out, folder / "part-bench.parquet")


def build_lake_apart(root: Path, scenes: int, *, seed: int = 0) -> None:
    """:func:`build_lake` in a child process, whose memory goes with it (see the module docstring)."""
    ctx = multiprocessing.get_context("fork")
    child = ctx.Process(target=build_lake, args=(root, scenes), kwargs={"seed": seed})
    child.start()
    child.join()
    if child.exitcode != 0:
        msg = f"building the bench lake {root} failed (exit code {child.exitcode})"
        raise RuntimeError(msg)


def _rates(lake: Path, steps: list[tuple[str, FeatureConfig]], picks: int) -> dict[str, tuple[float, float]]:
    """(picks/s, CPU seconds) of each step, run one after the other on ``lake`` from no features and
    no crops."""
    for table in ("features", "crops"):
        shutil.rmtree(lake / table, ignore_errors=True)
    rates = {}
    for name, config in steps:
        cpu = cpu_seconds()
        start = time.perf_counter()
        report = compute_features(lake, config)
        seconds = time.perf_counter() - start
        cpu = cpu_seconds() - cpu
        done = max(report.result.features, report.result.crops)
        if done != picks:
            msg = f"{name}: expected {picks} picks computed, got {done}"
            raise RuntimeError(msg)
        rates[name] = (picks / seconds, cpu)
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=1500)
    parser.add_argument("--repeat", type=int, default=3, help="runs per step; the fastest counts")
    parser.add_argument("--save", type=Path, help="write the picks/s to this JSON file")
    parser.add_argument("--against", type=Path, help="JSON of an earlier run: print the ratios to it")
    args = parser.parse_args()
    n = args.scenes
    with tempfile.TemporaryDirectory() as tmp:
        lake = Path(tmp) / "lake"
        build_lake_apart(lake, n)
        warmup = Path(tmp) / "warmup"
        build_lake_apart(warmup, 40, seed=1)
        # Warm-up: imports and the allocator's first touch of memory are not throughput.
        compute_features(warmup, FeatureConfig(crop_size=224))
        results: dict[str, dict[int, float]] = {}
        cpu_of_best: dict[str, dict[int, float]] = {}
        spins: list[tuple[float, float]] = []
        load_before = " ".join(f"{x:.2f}" for x in os.getloadavg())
        ctx = multiprocessing.get_context("fork")
        spin_pool = ctx.Pool(2)
        spin_pool.map(spin, [0, 0])  # start the spin workers
        for _ in range(args.repeat):
            spins += [spin_times(spin_pool) for _ in range(3)]
            for workers in (1, 2):
                base = FeatureConfig(workers=workers)
                runs = [
                    [
                        ("features", replace(base, compute_crops=False)),
                        ("crops 96 (features done)", replace(base, crop_size=96)),
                        ("crops 224 (features done)", replace(base, crop_size=224)),
                    ],
                    [("features + crops 96", replace(base, crop_size=96))],
                    [("features + crops 224", replace(base, crop_size=224))],
                ]
                for steps in runs:
                    for name, (rate, cpu) in _rates(lake, steps, n).items():
                        best = results.setdefault(name, {})
                        if rate > best.get(workers, 0.0):
                            best[workers] = rate
                            cpu_of_best.setdefault(name, {})[workers] = cpu
        spin_pool.close()
        spin_pool.join()
    load_after = " ".join(f"{x:.2f}" for x in os.getloadavg())
    cpus = os.cpu_count()
    print(
        f"\n{n} picks (one per scene) at {WIDTH}x{HEIGHT}, {cpus} CPUs; "
        f"picks/s end to end, best of {args.repeat}"
    )
    print("(plan, read, decode, compute, encode, write; 2 workers include starting the process pool)")
    print(f"load average (1, 5, 15 min): {load_before} before the rounds, {load_after} after")
    # Each the fastest of its runs, as for the steps: a ratio of two disturbed runs can exceed 2.
    ceiling, ratios = two_process_ratio(spins)
    print(
        f"this machine runs 2 CPU-bound processes {ceiling:.2f}x faster than 1 (single rounds "
        f"{min(ratios):.2f}-{max(ratios):.2f}); 2w/1w of {0.9 * ceiling:.2f} or more is 90% of it\n"
    )
    if args.save is not None:
        args.save.write_text(json.dumps({"scenes": n, "results": results}, indent=1))
    before: dict[str, dict[str, float]] = {}
    if args.against is not None:
        saved = json.loads(args.against.read_text())
        if saved["scenes"] != n:
            print(f"note: {args.against} was measured on {saved['scenes']} scenes, this run on {n}")
        before = saved["results"]
    _print_table(results, cpu_of_best, before)


def _print_table(
    results: dict[str, dict[int, float]],
    cpu: dict[str, dict[int, float]],
    before: dict[str, dict[str, float]],
) -> None:
    """Picks/s per step and worker count, and the CPU seconds of the 2-worker run over the 1-worker
    one; with ``before`` (JSON keys are strings) also the earlier picks/s and the ratio new/old."""
    head = f"| {'step':<26} | {'1 worker':>9} | {'2 workers':>9} | {'2w/1w':>5} | {'CPU 2w/1w':>9} |"
    rule = f"|{'-' * 28}|{'-' * 10}:|{'-' * 10}:|{'-' * 6}:|{'-' * 10}:|"
    if before:
        head += f" {'before 1w':>9} | {'x 1w':>5} | {'before 2w':>9} | {'x 2w':>5} |"
        rule += f"{'-' * 10}:|{'-' * 6}:|{'-' * 10}:|{'-' * 6}:|"
    print(head)
    print(rule)
    for name, by_workers in results.items():
        one, two = by_workers[1], by_workers[2]
        cpu_ratio = cpu[name][2] / cpu[name][1]
        line = f"| {name:<26} | {one:>9.0f} | {two:>9.0f} | {two / one:>5.2f} | {cpu_ratio:>9.2f} |"
        if name in before:
            old_one, old_two = before[name]["1"], before[name]["2"]
            line += f" {old_one:>9.0f} | {one / old_one:>5.2f} | {old_two:>9.0f} | {two / old_two:>5.2f} |"
        print(line)


if __name__ == "__main__":
    main()
