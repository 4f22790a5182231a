"""Ingest throughput on simulated logs: a user's rosbags loop vs ``pickeval ingest`` on 1 and 2 workers,
on every source and on one 400-scene source alone.

    python bench/ingest_throughput.py                 # simulates 2 cells x 400 scenes (ros2-mcap)
    python bench/ingest_throughput.py --scenes 80     # a quick, smaller run
    python bench/ingest_throughput.py --logs DIR      # any logs instead
    python bench/ingest_throughput.py --profile       # plus where one worker spends its time
    python bench/ingest_throughput.py --codecs auto lz4 zstd1   # (b) with each scene-image codec

(a) is the loop a user would write to read the same logs: one rosbags typestore built once, an
``AnyReader`` over each log, every message deserialised. It is the floor for any ingest. (b) and (c)
run the same code as ``pickeval ingest`` (in this process, after imports, so start-up is not timed;
message definitions are parsed anew every round, as by every ``pickeval ingest``) into a fresh lake,
(b) on 1 worker once per ``--codecs`` setting, (c) on 2 workers. (s) is how much faster this machine
runs two CPU-bound processes than one, measured in the same rounds: the ceiling for (c).

Steps take turns, round after round, so a load on a shared machine spreads over all of them; the
table gives the fastest round (least disturbed) and the range, and the load average before and after.
Goals: (b) <= 2x (a), and the 2 workers of (c) at least 90% of (s).

(d) is (b) on the first source alone (one cell's 400 scenes), against (a1), the loop over that one log:
the figure of one source, which no second source's reading overlaps with the first's commit. (e) is
the ``pickeval ingest`` command on that source, a process of its own, and (v) the ``pickeval version``
command in the same round: (e) - (v) is the command net of the command line's start. When (d)/(a1)
exceeds 2.0 the bench prints where (d)'s time goes (a profile, by own time).

One worker is not one core: the scene-image blobs encode on a thread of their own beside the reading
(zstd and lz4 release the GIL), so (b) keeps about 1.25 cores busy, and the wall-time ratio (b)/(c)
can be at most 2 / 1.25 = 1.6 on two cores however good the pool. What the pool is meant to deliver
is the work done per second: so the executor is measured as (b)'s CPU seconds over (c)'s wall time,
the speed-up over one core that does (b)'s work, against (s). The CPU seconds of every step (this
process and the workers it started) are printed beside its wall time. Then every codec on every image column
(encode and decode ms, kB, compression ratio) and the time to load one scene's images back.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import multiprocessing
import os
import pstats
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from _machine import cpu_seconds, spin, spin_times, two_process_ratio
from cli_start import start_times
from rosbags.highlevel import AnyReader

from pickeval.ingest.commit import LakeCommitter
from pickeval.ingest.pipeline import IngestOptions
from pickeval.ingest.pipeline import ingest as ingest_logs
from pickeval.lake import Lake
from pickeval.lake.manifest import source_files
from pickeval.logs.msgtypes import shared_resolver
from pickeval.logs.reader import find_logs
from pickeval.schemas.images import AUTO, CODECS, codecs_label, decode_image, encode_image, scene_codecs
from pickeval.schemas.typestore import ros1_typestore, ros2_typestore

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore


def simulate(out: Path, *, scenes: int, cells: int, fmt: str) -> Path:
    command = [sys.executable, "-m", "pickeval.cli", "simulate", "--config", "item-cell.toml"]
    command += ["--scenes", str(scenes), "--cells", str(cells), "--out", str(out), "--format", fmt]
    command += ["--workers", str(min(cells, os.cpu_count() or 1))]  # untimed: as fast as it goes
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        tail = done.stderr.strip()[-500:]
        sys.exit(f"`pickeval simulate` failed ({done.returncode}): {tail}; or pass --logs DIR")
    return out


def bare_read(logs: list[Path], stores: dict[str, Typestore]) -> int:
    """The loop a user would write: every message of every log deserialised through rosbags'
    ``AnyReader``, with the typestores in ``stores`` (built once, outside the timed rounds, as a
    user's script builds its typestore once). Returns the number of messages."""
    count = 0
    for log in logs:
        store = stores["ros1" if log.suffix == ".bag" else "ros2"]
        with AnyReader([log], default_typestore=store) as reader:
            for connection, _, raw in reader.messages():
                reader.deserialize(raw, connection.msgtype)
                count += 1
    return count


def timed(fn: object, *args: object, **kwargs: object) -> tuple[float, object]:
    started = time.perf_counter()
    result = fn(*args, **kwargs)  # type: ignore[operator]
    return time.perf_counter() - started, result


COMMIT_MS: list[float] = []
"""Wall milliseconds of each source's commit (`LakeCommitter.commit`) in the 1-worker ingests."""


def _timed_commits() -> None:
    """Time every source's commit: the lake transaction (one Delta commit per table, then the
    manifest's) that makes a staged source part of the lake."""
    original = LakeCommitter.commit

    def commit(self: LakeCommitter, result: object) -> object:
        started = time.perf_counter()
        try:
            return original(self, result)  # type: ignore[arg-type]
        finally:
            COMMIT_MS.append((time.perf_counter() - started) * 1000)

    LakeCommitter.commit = commit  # type: ignore[assignment,method-assign]


def ingest(
    logs_dir: Path, lake: Path, workers: int, *, codec: str = AUTO, profile: bool = False
) -> tuple[float, float, str]:
    """Wall seconds, CPU seconds and (with ``profile``) the profile of one ingest into a fresh lake;
    ``logs_dir`` is a folder of logs or one log."""
    shutil.rmtree(lake, ignore_errors=True)
    # The lake the step before wrote is on disk before this one starts: its write-back would
    # otherwise take CPU from this step (both cores, on two workers) at a time that depends on the order.
    os.sync()
    # Each `pickeval ingest` process parses the logs' message definitions anew: so does every run here.
    shared_resolver.cache_clear()
    profiler = cProfile.Profile() if profile else None
    cpu = cpu_seconds()
    started = time.perf_counter()
    if profiler is not None:
        profiler.enable()
    report = ingest_logs([logs_dir], lake, options=IngestOptions(workers=workers, codec=codec))
    if profiler is not None:
        profiler.disable()
    seconds = time.perf_counter() - started
    cpu = cpu_seconds() - cpu
    bad = [r for r in report.results if r.status not in ("ok", "partial")]
    if bad:
        sys.exit(f"ingest failed: {bad[0].message}")
    text = ""
    if profiler is not None:
        buffer = io.StringIO()
        pstats.Stats(profiler, stream=buffer).sort_stats("tottime").print_stats(15)
        text = buffer.getvalue()
    return seconds, cpu, text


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


def command_seconds(args: list[str], lake: Path | None = None) -> tuple[float, float]:
    """Wall and CPU seconds of one ``pickeval`` command, a process of its own (into a fresh ``lake``)."""
    if lake is not None:
        shutil.rmtree(lake, ignore_errors=True)
        os.sync()
    return start_times([sys.executable, "-m", "pickeval.cli", *args])


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def spread(times: list[float]) -> str:
    return f"{min(times):.2f}-{max(times):.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--logs", type=Path, help="logs to ingest (default: simulate them)")
    parser.add_argument("--scenes", type=int, default=400, help="scenes per cell when simulating")
    parser.add_argument("--cells", type=int, default=2, help="cells (sources) when simulating")
    parser.add_argument("--format", default="ros2-mcap", choices=("ros2-mcap", "ros2-sqlite3", "ros1"))
    parser.add_argument("--profile", action="store_true", help="profile the 1-worker ingest")
    parser.add_argument("--repeat", type=int, default=3, help="rounds of every step; the fastest counts")
    parser.add_argument(
        "--codecs",
        nargs="+",
        default=[AUTO],
        help="scene-image codec settings to time (b) with; the first is also used for (c)",
    )
    args = parser.parse_args()
    _timed_commits()

    work = Path(tempfile.mkdtemp(prefix="pickeval-bench-"))
    ctx = multiprocessing.get_context("fork")
    try:
        logs_dir = args.logs or simulate(work / "logs", scenes=args.scenes, cells=args.cells, fmt=args.format)
        logs = find_logs([logs_dir])
        size_mb = sum(f.stat().st_size for log in logs for f in source_files(log)) / 1e6
        stores = {"ros1": ros1_typestore(), "ros2": ros2_typestore()}
        bare_read(logs[:1], stores)  # warm the page cache
        profile = (
            ingest(logs_dir, work / "lake1", 1, codec=args.codecs[0], profile=True)[2] if args.profile else ""
        )
        load_before = load_average()
        # Rounds of every step in turn, the fastest of each counting: the machine may be shared, the
        # minimum is the least disturbed run, and taking turns spreads any disturbance over all steps.
        steps: dict[str, list[float]] = {"a": [], "c": [], **{f"b:{codec}": [] for codec in args.codecs}}
        steps |= {"a1": [], "d": [], "e": [], "v": []}
        cpus: dict[str, list[float]] = {name: [] for name in steps}
        spins: list[tuple[float, float]] = []
        messages = 0
        with ctx.Pool(2) as pool:
            pool.map(spin, [0, 0])  # start the spin workers
            for _ in range(args.repeat):
                cpu = cpu_seconds()
                seconds, messages = timed(bare_read, logs, stores)  # type: ignore[assignment]
                steps["a"].append(seconds)
                cpus["a"].append(cpu_seconds() - cpu)
                for codec in args.codecs:
                    seconds, cpu, _ = ingest(logs_dir, work / "lake1", 1, codec=codec)
                    steps[f"b:{codec}"].append(seconds)
                    cpus[f"b:{codec}"].append(cpu)
                seconds, cpu, _ = ingest(logs_dir, work / "lake2", 2, codec=args.codecs[0])
                steps["c"].append(seconds)
                cpus["c"].append(cpu)
                cpu = cpu_seconds()
                steps["a1"].append(timed(bare_read, logs[:1], stores)[0])
                cpus["a1"].append(cpu_seconds() - cpu)
                seconds, cpu, _ = ingest(logs[0], work / "lake3", 1, codec=args.codecs[0])
                steps["d"].append(seconds)
                cpus["d"].append(cpu)
                lake3 = work / "lake3"
                one = [str(logs[0]), "--lake", str(lake3), "--workers", "1", "--codec", args.codecs[0]]
                for key, command, fresh in (("e", ["ingest", *one], lake3), ("v", ["version"], None)):
                    seconds, cpu = command_seconds(command, fresh)
                    steps[key].append(seconds)
                    cpus[key].append(cpu)
                spins += [spin_times(pool) for _ in range(3)]
        load_after = load_average()
        best = {name: min(times) for name, times in steps.items()}
        least_cpu = {
            name: min(times) for name, times in cpus.items() if times
        }  # the least disturbed, as above
        a, b, c = best["a"], best[f"b:{args.codecs[0]}"], best["c"]
        b_cpu = least_cpu[f"b:{args.codecs[0]}"]
        # Each the fastest of its runs, as for the steps: a ratio of two disturbed runs can exceed 2.
        ceiling, ratios = two_process_ratio(spins)
        ingest(logs_dir, work / "lake1", 1, codec=args.codecs[0])  # the lake read back below
        scenes = Lake(work / "lake1").table("scenes", columns=["scene_id"]).num_rows
        ingest(logs[0], work / "lake3", 1, codec=args.codecs[0])
        one_scenes = Lake(work / "lake3").table("scenes", columns=["scene_id"]).num_rows
        one_mb = sum(f.stat().st_size for f in source_files(logs[0])) / 1e6
        a1, d, e, v = best["a1"], best["d"], best["e"], best["v"]

        print(f"{len(logs)} logs, {size_mb:.1f} MB, {messages} messages, {scenes} scenes; "
              f"fastest of {args.repeat} rounds")  # fmt: skip
        print(f"load average (1, 5, 15 min): {load_before} before the rounds, {load_after} after")
        print(f"{'step':<38}{'best s':>8}{'range s':>12}{'CPU s':>8}{'ms/scene':>10}{'MB/s':>8}  ratio")
        rows = [("(a) user's AnyReader loop", "a", "")]
        for codec in args.codecs:
            key = f"b:{codec}"
            rows.append((f"(b) ingest, 1 worker, codec {codec}", key, f"(b)/(a) = {best[key] / a:.2f}x time"))
        rows.append((f"(c) ingest, 2 workers, codec {args.codecs[0]}", "c", f"(b)/(c) = {b / c:.2f}x faster"))
        for name, key, ratio in rows:
            seconds = best[key]
            print(f"{name:<38}{seconds:>8.2f}{spread(steps[key]):>12}{least_cpu[key]:>8.2f}"
                  f"{seconds / scenes * 1e3:>10.2f}"
                  f"{size_mb / seconds:>8.1f}  {ratio}")  # fmt: skip
        print(f"{'(s) 2 spin processes vs 1':<38}{'':>8}{spread(ratios):>12}{'':>8}{'':>10}{'':>8}  "
              f"(s) = {ceiling:.2f}x faster")  # fmt: skip
        speedup = b_cpu / c  # (b)'s work, done by (c), over one core doing it
        print(f"(b) keeps {b_cpu / b:.2f} cores busy; (c) does (b)'s {b_cpu:.2f} CPU s in {c:.2f} s: "
              f"{speedup:.2f}x one core ((c) itself used {least_cpu['c']:.2f} CPU s)")  # fmt: skip
        print(f"goals: (b)/(a) <= 2.00 -> {'met' if b / a <= 2 else 'missed'}; "
              f"(b) CPU / (c) >= 90% of (s) -> {speedup / ceiling:.0%}, "
              f"{'met' if speedup >= 0.9 * ceiling else 'missed'}")  # fmt: skip
        print(f"\none source alone: {logs[0].name}, {one_mb:.1f} MB, {one_scenes} scenes")
        single = [
            ("(a1) user's AnyReader loop", "a1", "", one_scenes),
            ("(d) ingest, 1 worker", "d", f"(d)/(a1) = {d / a1:.2f}x time", one_scenes),
            ("(e) `pickeval ingest`, 1 worker", "e", f"(e)/(a1) = {e / a1:.2f}x time", one_scenes),
            ("(v) `pickeval version`", "v", "the command line's start", 0),
        ]
        for name, key, ratio, count in single:
            seconds = best[key]
            per_scene = f"{seconds / count * 1e3:>10.2f}" if count else f"{'':>10}"
            cpu_text = f"{least_cpu[key]:>8.2f}"
            print(f"{name:<38}{seconds:>8.2f}{spread(steps[key]):>12}{cpu_text}{per_scene}{'':>8}  {ratio}")
        e_cpu = least_cpu["e"] - least_cpu["v"]
        print(f"(e) net of the start ((e) - (v)): {e - v:.2f} s = {(e - v) / a1:.2f}x (a1); "
              f"CPU {e_cpu:.2f} s "
              f"= {e_cpu / least_cpu['a1']:.2f}x (a1)'s, (d) {least_cpu['d'] / least_cpu['a1']:.2f}x; "
              f"goal (d)/(a1) <= 2.00 -> {'met' if d / a1 <= 2 else 'missed'}")  # fmt: skip
        if d / a1 > 2:
            where = ingest(logs[0], work / "lake3", 1, codec=args.codecs[0], profile=True)[2]
            print("\nwhere (d)'s time goes, by own time:\n" + where)
        print(
            f"commit per source: median {statistics.median(COMMIT_MS):.1f} ms, max {max(COMMIT_MS):.1f} ms "
            f"over {len(COMMIT_MS)} commits (one lake transaction each)"
        )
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
