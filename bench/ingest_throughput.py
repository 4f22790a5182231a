"""Ingest throughput on simulated logs: bare read vs ``pickeval ingest`` with 1 and 2 workers.

    python bench/ingest_throughput.py                 # simulates 2 cells x 40 scenes (ros2-mcap)
    python bench/ingest_throughput.py --logs DIR      # any logs instead
    python bench/ingest_throughput.py --profile       # plus where one worker spends its time
    python bench/ingest_throughput.py --codecs auto lz4 zstd1   # (b) with each scene-image codec

(a) reads and deserialises every message of every log with rosbags' AnyReader, the floor for any
ingest; (b) and (c) run the same code as ``pickeval ingest`` (in this process, after imports, so
start-up is not timed) into a fresh lake, (b) once per ``--codecs`` setting. Goals: (b) <= 2x (a),
and (c) >= 1.8x faster than (b). Then every codec on every image column (encode and decode ms, kB,
compression ratio) and the time to load one scene's images back.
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
from dataclasses import dataclass
from pathlib import Path

from rosbags.highlevel import AnyReader

from pickeval.ingest.pipeline import IngestOptions, ingest_sources
from pickeval.lake import Lake
from pickeval.lake.manifest import source_files
from pickeval.logs.msgtypes import shared_resolver
from pickeval.logs.reader import find_logs
from pickeval.schemas.images import AUTO, CODECS, codecs_label, decode_image, encode_image, scene_codecs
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


def ingest(
    logs_dir: Path, lake: Path, workers: int, *, codec: str = AUTO, profile: bool = False
) -> tuple[float, str]:
    shutil.rmtree(lake, ignore_errors=True)
    # Each `pickeval ingest` process parses the logs' message definitions anew: so does every run here.
    shared_resolver.cache_clear()
    profiler = cProfile.Profile() if profile else None
    started = time.perf_counter()
    if profiler is not None:
        profiler.enable()
    report = ingest_sources([logs_dir], lake, options=IngestOptions(workers=workers, codec=codec))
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


COLUMNS = ("rgb", "depth", "instances")


@dataclass(frozen=True)
class CodecRow:
    codec: str
    column: str
    encode_ms: float  # means over the sampled scenes, each the fastest of 3 runs
    decode_ms: float
    kilobytes: float
    raw_kilobytes: float


def codec_rows(lake: Path, samples: int = 8) -> list[CodecRow]:
    """Every codec on every image column of ``samples`` scenes spread across the lake."""
    ids = Lake(lake).table("scenes", columns=["scene_id"])["scene_id"].to_pylist()
    loaded = Lake(lake).scene_images().load(ids[:: max(len(ids) // samples, 1)])
    rows = []
    for codec in CODECS:
        for column in COLUMNS:
            arrays = [a for images in loaded.values() if (a := getattr(images, column)) is not None]
            encode_s = decode_s = size = raw = 0.0
            for array in arrays:
                encode, blob = min((timed(encode_image, array, codec=codec) for _ in range(3)), key=first)
                encode_s += encode
                decode_s += min(timed(decode_image, blob)[0] for _ in range(3))
                size += len(blob)  # type: ignore[arg-type]
                raw += array.nbytes
            n = max(len(arrays), 1)
            rows.append(
                CodecRow(codec, column, encode_s / n * 1e3, decode_s / n * 1e3, size / n / 1e3, raw / n / 1e3)
            )
    return rows


def print_codec_table(rows: list[CodecRow]) -> None:
    """One line per codec and column, and per setting (codec or auto) the sum over a scene."""
    by_key = {(r.codec, r.column): r for r in rows}
    print(f"\n{'codec':<8}{'column':<11}{'encode ms':>10}{'decode ms':>10}{'kB':>8}{'ratio':>7}")
    for setting in (*CODECS, AUTO):
        chosen = [by_key[(codec, column)] for column, codec in scene_codecs(setting).items()]
        if setting != AUTO:
            for r in chosen:
                ratio = r.raw_kilobytes / r.kilobytes
                print(f"{setting:<8}{r.column:<11}{r.encode_ms:>10.2f}{r.decode_ms:>10.2f}"
                      f"{r.kilobytes:>8.0f}{ratio:>7.2f}")  # fmt: skip
        enc, dec = sum(r.encode_ms for r in chosen), sum(r.decode_ms for r in chosen)
        size, raw = sum(r.kilobytes for r in chosen), sum(r.raw_kilobytes for r in chosen)
        label = f"{setting}: {codecs_label(scene_codecs(setting))}" if setting == AUTO else setting
        print(f"{'':<8}{'scene':<11}{enc:>10.2f}{dec:>10.2f}{size:>8.0f}{raw / size:>7.2f}  {label}")


def first(pair: tuple[float, object]) -> float:
    return pair[0]


def scene_load_ms(lake: Path, samples: int = 20) -> tuple[float, float]:
    """Median ms to load one scene's images: cold (``load_scene_images``) and with a kept index."""
    ids = Lake(lake).table("scenes", columns=["scene_id"])["scene_id"].to_pylist()
    picked = ids[:: max(len(ids) // samples, 1)]
    cold = statistics.median(timed(lambda ids: Lake(lake).scene_images().load(ids), [i])[0] for i in picked)
    index = Lake(lake).scene_images()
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
    parser.add_argument("--repeat", type=int, default=5, help="rounds of every step; the fastest counts")
    parser.add_argument(
        "--codecs",
        nargs="+",
        default=[AUTO, "zstd1"],
        help="scene-image codec settings to time (b) with; the first is also used for (c)",
    )
    args = parser.parse_args()

    work = Path(tempfile.mkdtemp(prefix="pickeval-bench-"))
    try:
        logs_dir = args.logs or simulate(work / "logs", scenes=args.scenes, cells=args.cells, fmt=args.format)
        logs = find_logs([logs_dir])
        size_mb = sum(f.stat().st_size for log in logs for f in source_files(log)) / 1e6
        bare_read(logs[:1])  # warm the page cache and the typestores
        profile = (
            ingest(logs_dir, work / "lake1", 1, codec=args.codecs[0], profile=True)[1] if args.profile else ""
        )
        # Rounds of every step in turn, the fastest of each counting: the machine may be shared, the
        # minimum is the least disturbed run, and taking turns spreads any disturbance over all steps.
        steps: dict[str, list[float]] = {"a": [], "c": [], **{f"b:{codec}": [] for codec in args.codecs}}
        messages = 0
        for _ in range(args.repeat):
            seconds, messages = timed(bare_read, logs)  # type: ignore[assignment]
            steps["a"].append(seconds)
            for codec in args.codecs:
                steps[f"b:{codec}"].append(ingest(logs_dir, work / "lake1", 1, codec=codec)[0])
            steps["c"].append(ingest(logs_dir, work / "lake2", 2, codec=args.codecs[0])[0])
        best = {name: min(times) for name, times in steps.items()}
        a, b, c = best["a"], best[f"b:{args.codecs[0]}"], best["c"]
        ingest(logs_dir, work / "lake1", 1, codec=args.codecs[0])  # the lake read back below
        scenes = Lake(work / "lake1").table("scenes", columns=["scene_id"]).num_rows

        print(f"{len(logs)} logs, {size_mb:.1f} MB, {messages} messages, {scenes} scenes; "
              f"fastest of {args.repeat} rounds")  # fmt: skip
        print(f"{'step':<38}{'s':>7}{'MB/s':>8}{'scenes/s':>10}  ratio")
        rows = [("(a) bare read+deserialize", a, "")]
        for codec in args.codecs:
            seconds = best[f"b:{codec}"]
            rows.append(
                (f"(b) ingest, 1 worker, codec {codec}", seconds, f"(b)/(a) = {seconds / a:.2f}x time")
            )
        rows.append((f"(c) ingest, 2 workers, codec {args.codecs[0]}", c, f"(b)/(c) = {b / c:.2f}x faster"))
        for name, seconds, ratio in rows:
            print(f"{name:<38}{seconds:>7.2f}{size_mb / seconds:>8.1f}{scenes / seconds:>10.1f}  {ratio}")
        ceiling = parallel_ceiling()
        print(f"goals: (b)/(a) <= 2.00 -> {'met' if b / a <= 2 else 'missed'}; "
              f"(b)/(c) >= 1.80 -> {'met' if b / c >= 1.8 else 'missed'} "
              f"(this machine runs 2 CPU-bound processes {ceiling:.2f}x faster than 1)")  # fmt: skip
        print_codec_table(codec_rows(work / "lake1"))
        cold, warm = scene_load_ms(work / "lake1")
        print(
            f"\none scene's images from the lake (codec {args.codecs[0]}): {cold:.1f} ms cold, "
            f"{warm:.1f} ms with a SceneImageIndex (medians)"
        )
        if profile:
            print("\nprofile of (b), by own time:\n" + profile)
    finally:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
