"""Ingest throughput on simulated logs: bare read vs ``pickeval ingest`` with 1 and 2 workers.

    python bench/ingest_throughput.py                 # simulates 2 cells x 40 scenes (ros2-mcap)
    python bench/ingest_throughput.py --logs DIR      # any logs instead
    python bench/ingest_throughput.py --profile       # plus where one worker spends its time

(a) reads and deserialises every message of every log with rosbags' AnyReader, the floor for any
ingest; (b) and (c) run the same code as ``pickeval ingest`` (in this process, after imports, so
start-up is not timed) into a fresh lake. Goals: (b) <= 2x (a), and (c) >= 1.8x faster than (b).
Then the image codecs on one scene of the lake and the time to load one scene's images.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import multiprocessing
import pstats
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rosbags.highlevel import AnyReader

from pickeval.ingest.lake import SceneImageIndex, load_scene_images, read_table
from pickeval.ingest.manifest import source_files
from pickeval.ingest.pipeline import IngestOptions, ingest_sources
from pickeval.ingest.reader import find_logs
from pickeval.schemas.images import decode_image, encode_image
from pickeval.schemas.typestore import ros1_typestore, ros2_typestore


def simulate(out: Path, *, scenes: int, cells: int, fmt: str) -> Path:
    command = [sys.executable, "-m", "pickeval.cli", "simulate", "--config", "item-cell.toml"]
    command += ["--scenes", str(scenes), "--cells", str(cells), "--out", str(out), "--format", fmt]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = done.stderr.strip()[-500:]
        sys.exit(f"`pickeval simulate` failed ({done.returncode}): {tail}; or pass --logs DIR")
    return out


def bare_read(logs: list[Path]) -> int:
    """Read and deserialise every message; returns the number of messages."""
    count = 0
    for log in logs:
        store = ros1_typestore() if log.suffix == ".bag" else ros2_typestore()
        with AnyReader([log], default_typestore=store) as reader:
            for connection, _, raw in reader.messages():
                reader.deserialize(raw, connection.msgtype)
                count += 1
    return count


def timed(fn: object, *args: object, **kwargs: object) -> tuple[float, object]:
    started = time.perf_counter()
    result = fn(*args, **kwargs)  # type: ignore[operator]
    return time.perf_counter() - started, result


def ingest(logs_dir: Path, lake: Path, workers: int, *, profile: bool = False) -> tuple[float, str]:
    shutil.rmtree(lake, ignore_errors=True)
    profiler = cProfile.Profile() if profile else None
    started = time.perf_counter()
    if profiler is not None:
        profiler.enable()
    report = ingest_sources([logs_dir], lake, options=IngestOptions(workers=workers))
    if profiler is not None:
        profiler.disable()
    seconds = time.perf_counter() - started
    bad = [r for r in report.results if r.status not in ("ok", "partial")]
    if bad:
        sys.exit(f"ingest failed: {bad[0].message}")
    text = ""
    if profiler is not None:
        buffer = io.StringIO()
        pstats.Stats(profiler, stream=buffer).sort_stats("tottime").print_stats(15)
        text = buffer.getvalue()
    return seconds, text


def codec_table(lake: Path) -> list[tuple[str, float, float, int]]:
    """Per codec: ms to encode and to decode the three images of one scene, and their bytes."""
    scene_id = read_table(lake, "scenes", columns=["scene_id"])["scene_id"][0].as_py()
    images = load_scene_images(lake, [scene_id])[scene_id]
    arrays = [a for a in (images.rgb, images.depth, images.instances) if a is not None]
    rows = []
    for codec in ("zstd1", "png"):
        encode_s, decode_s = [], []
        for _ in range(5):
            started = time.perf_counter()
            blobs = [encode_image(a, codec=codec) for a in arrays]
            encode_s.append(time.perf_counter() - started)
            started = time.perf_counter()
            for blob in blobs:
                decode_image(blob)
            decode_s.append(time.perf_counter() - started)
        rows.append(
            (
                codec,
                statistics.median(encode_s) * 1e3,
                statistics.median(decode_s) * 1e3,
                sum(map(len, blobs)),
            )
        )
    return rows


def scene_load_ms(lake: Path, samples: int = 20) -> tuple[float, float]:
    """Median ms to load one scene's images: cold (``load_scene_images``) and with a kept index."""
    ids = read_table(lake, "scenes", columns=["scene_id"])["scene_id"].to_pylist()
    picked = ids[:: max(len(ids) // samples, 1)]
    cold = statistics.median(timed(load_scene_images, lake, [i])[0] for i in picked)
    index = SceneImageIndex(lake)
    warm = statistics.median(timed(index.load, [i])[0] for i in picked)
    return cold * 1e3, warm * 1e3


def _spin(_: int) -> float:
    started = time.perf_counter()
    total = 0
    for i in range(5_000_000):
        total += i
    return time.perf_counter() - started


def parallel_ceiling() -> float:
    """How much faster this machine runs 2 CPU-bound processes than 1 (2.0 on two real cores)."""
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(2) as pool:
        pool.map(_spin, [0, 0])  # start the workers
        alone = timed(pool.map, _spin, [0])[0]
        both = timed(pool.map, _spin, [0, 0])[0]
    return 2 * alone / both if both > 0 else float("nan")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--logs", type=Path, help="logs to ingest (default: simulate them)")
    parser.add_argument("--scenes", type=int, default=40, help="scenes per cell when simulating")
    parser.add_argument("--cells", type=int, default=2)
    parser.add_argument("--format", default="ros2-mcap", choices=("ros2-mcap", "ros2-sqlite3", "ros1"))
    parser.add_argument("--profile", action="store_true", help="profile the 1-worker ingest")
    parser.add_argument("--repeat", type=int, default=3, help="runs per step; the fastest counts")
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="pickeval-bench-"))
    try:
        logs_dir = args.logs or simulate(work / "logs", scenes=args.scenes, cells=args.cells, fmt=args.format)
        logs = find_logs([logs_dir])
        size_mb = sum(f.stat().st_size for log in logs for f in source_files(log)) / 1e6
        bare_read(logs[:1])  # warm the page cache and the typestores
        # Best of --repeat runs: the machine may be shared, and the minimum is the least disturbed.
        a, messages = min(timed(bare_read, logs) for _ in range(args.repeat))
        profile = ingest(logs_dir, work / "lake1", 1, profile=True)[1] if args.profile else ""
        b = min(ingest(logs_dir, work / "lake1", 1)[0] for _ in range(args.repeat))
        c = min(ingest(logs_dir, work / "lake2", 2)[0] for _ in range(args.repeat))
        scenes = read_table(work / "lake1", "scenes", columns=["scene_id"]).num_rows

        print(f"{len(logs)} logs, {size_mb:.1f} MB, {messages} messages, {scenes} scenes")
        print(f"{'step':<28}{'s':>8}{'MB/s':>9}{'scenes/s':>10}  ratio")
        rows = [
            ("(a) bare read+deserialize", a, ""),
            ("(b) ingest, 1 worker", b, f"(b)/(a) = {b / a:.2f}x time"),
        ]
        rows.append(("(c) ingest, 2 workers", c, f"(b)/(c) = {b / c:.2f}x faster"))
        for name, seconds, ratio in rows:
            print(f"{name:<28}{seconds:>8.2f}{size_mb / seconds:>9.1f}{scenes / seconds:>10.1f}  {ratio}")
        ceiling = parallel_ceiling()
        print(f"goals: (b)/(a) <= 2.00 -> {'met' if b / a <= 2 else 'missed'}; "
              f"(b)/(c) >= 1.80 -> {'met' if b / c >= 1.8 else 'missed'} "
              f"(this machine runs 2 CPU-bound processes {ceiling:.2f}x faster than 1)")  # fmt: skip
        print("\nimages of one scene    encode ms  decode ms     bytes")
        for codec, enc, dec, size in codec_table(work / "lake1"):
            print(f"{codec:<22}{enc:>10.1f}{dec:>11.1f}{size:>10}")
        cold, warm = scene_load_ms(work / "lake1")
        print(
            f"one scene's images from the lake: {cold:.1f} ms cold, "
            f"{warm:.1f} ms with a SceneImageIndex (medians)"
        )
        if profile:
            print("\nprofile of (b), by own time:\n" + profile)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
