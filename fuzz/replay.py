"""What one fuzzed input costs the harness, uninstrumented: ``python fuzz/replay.py FORMAT WORKDIR``.

libFuzzer cannot measure this itself: without coverage it keeps no seed and mutates one empty input.
So this reads every file of WORKDIR/corpus (the seeds and what an instrumented ``make fuzz`` kept:
the inputs libFuzzer mutates, so their costs are those of the inputs it runs) through the harness of
fuzz/target.py, uninstrumented, PASSES times (FUZZ_REPLAY_PASSES, default 3; the first pass builds
the typestores and the generated decoders, as a fuzzing process does once), and prints the inputs per
second of the later passes, the median and slowest costs, and the slowest files. Crashes are kept under
WORKDIR/crashes as in a fuzzing run. With FUZZ_PROFILE=1 it prints cProfile's top functions as well.

Usage: python fuzz/replay.py FORMAT WORKDIR
"""

from __future__ import annotations

import cProfile
import os
import pstats
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("FUZZ_INSTRUMENT", "0")  # FUZZ_INSTRUMENT=1: what instrumentation adds
HERE = Path(__file__).resolve().parent
sys.path[:0] = [str(HERE), str(HERE.parent)]  # target.py beside this file, this checkout's pickeval

from target import Harness  # noqa: E402  (after FUZZ_INSTRUMENT is set: target.py imports the readers)


def replay(harness: Harness, files: list[Path], passes: int) -> dict[Path, float]:
    """The least time each file took over ``passes`` reads after the first (the warm cost)."""
    data = {f: f.read_bytes() for f in files}
    costs: dict[Path, float] = {}
    for i in range(passes):
        for f, payload in data.items():
            start = time.process_time()  # CPU time: a loaded machine inflates wall time, not this
            harness.one(payload)
            took = time.process_time() - start
            if i:
                costs[f] = min(costs.get(f, took), took)
    return costs


def main(argv: list[str]) -> int:
    fmt, workdir = argv[0], Path(argv[1])
    files = sorted(p for p in (workdir / "corpus").iterdir() if p.is_file())
    passes = max(2, int(os.environ.get("FUZZ_REPLAY_PASSES", "3")))
    harness = Harness(fmt, workdir)
    profile = cProfile.Profile() if os.environ.get("FUZZ_PROFILE") == "1" else None
    if profile:
        replay(harness, files, 1)  # warm the caches outside the profile
        profile.enable()
    costs = replay(harness, files, passes)
    if profile:
        profile.disable()
        pstats.Stats(profile).sort_stats("cumulative").print_stats(30)
    total = sum(costs.values())
    mode = "uninstrumented" if os.environ["FUZZ_INSTRUMENT"] == "0" else "instrumented"
    ordered = sorted(costs.values())
    sizes = [len(f.read_bytes()) for f in files]
    print(
        f"replay {fmt}: {len(files)} inputs (median {statistics.median(sizes)} bytes), "
        f"{len(files) / total:.0f} inputs per CPU second, warm, {mode}; cost median "
        f"{statistics.median(ordered) * 1e3:.2f} ms, 90th percentile "
        f"{ordered[int(0.9 * (len(ordered) - 1))] * 1e3:.2f} ms, slowest {ordered[-1] * 1e3:.1f} ms; "
        f"crashes {harness.crashes}"
    )
    for f, cost in sorted(costs.items(), key=lambda kv: -kv[1])[:5]:
        print(f"  {cost * 1e3:8.2f} ms  {f.stat().st_size:>7} bytes  {f.name}")
    harness.write_stats(time.monotonic())
    return 1 if harness.crashes else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
