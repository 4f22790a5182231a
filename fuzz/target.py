"""One coverage-guided fuzzing process (atheris, libFuzzer) of one log format; started by fuzz/run.py.

Usage: python fuzz/target.py FORMAT WORKDIR [libFuzzer arguments...]

FORMAT is ``mcap`` (an MCAP file), ``ros1`` (a .bag), ``ros2`` (a rosbag2 sqlite3 storage file, read
on its own as ``pickeval ingest`` reads a lone ``.db3``) or ``metadata`` (a rosbag2 directory whose
metadata.yaml is the input, beside a fixed MCAP storage file). Each input is written to a file in
memory (/dev/shm) and read the way ``pickeval ingest`` reads a log: opened, every message decoded, its
losses and counts read. A :class:`~pickeval.errors.PickevalError` is the reader's refusal and is fine;
any other exception is a crash: its first input and traceback are saved per signature (exception type
and the innermost frame) under WORKDIR/crashes and fuzzing goes on. The process bounds its own address
space (RLIMIT_AS) at its size after the imports plus FUZZ_MEMORY_MB, so an input that makes a reader
allocate without bound ends as a MemoryError crash rather than as a machine out of memory. Counters are
written to WORKDIR/stats.json about twice a second (libFuzzer ends the process without running Python's
exit handlers).

The parsing code (``pickeval.logs``, ``mcap``, ``rosbags``) is instrumented for coverage unless
FUZZ_INSTRUMENT=0, which measures what the harness itself costs an input: libFuzzer then mutates the
seeds blind.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import resource
import shutil
import sys
import time
import traceback
from pathlib import Path

import atheris  # type: ignore[import-untyped]

# Only the code that parses an input is instrumented: the coverage libFuzzer steers by, and each
# instrumented line costs every input that runs it.
PARSERS = ["pickeval.logs", "mcap", "rosbags"]
with (
    atheris.instrument_imports(include=PARSERS)
    if os.environ.get("FUZZ_INSTRUMENT", "1") != "0"
    else contextlib.nullcontext()
):
    from pickeval.errors import PickevalError
    from pickeval.logs.reader import open_log

# The adversarial suite's bound: chunks may inflate to 8 MiB (tests/adversarial/test_logs_zstd_bomb.py),
# and so may file-compressed splits.
CEILING = 8 * 1024 * 1024


class Harness:
    def __init__(self, fmt: str, workdir: Path) -> None:
        self.fmt = fmt
        self.workdir = workdir
        self.crash_dir = workdir / "crashes"
        self.crash_dir.mkdir(parents=True, exist_ok=True)
        scratch_root = Path("/dev/shm") if Path("/dev/shm").is_dir() else workdir
        self.scratch = scratch_root / f"pickeval-fuzz-{fmt}-{os.getpid()}"
        shutil.rmtree(self.scratch, ignore_errors=True)
        self.scratch.mkdir(parents=True)
        fixed = workdir / "fixed"  # the other half of a bag directory (run.py puts it there)
        if fmt == "mcap":
            self.input = self.scratch / "input.mcap"
            self.log = self.input
        elif fmt == "ros1":
            self.input = self.scratch / "input.bag"
            self.log = self.input
        elif fmt == "ros2":
            # Read on its own: in a bag directory, parsing a fixed metadata.yaml (pure-Python YAML)
            # took 80 % of each input's time; the metadata format fuzzes that file against storage.
            self.input = self.scratch / "input.db3"
            self.log = self.input
        else:
            bag = self.scratch / "bag"
            shutil.copytree(fixed, bag)
            self.log = bag
            self.input = bag / "metadata.yaml"
        self.inputs = 0
        self.crashes = 0
        self.signatures: dict[str, int] = {}
        self.started = time.monotonic()
        self.cpu_started = time.process_time()
        self.last_write = 0.0

    def read(self) -> None:
        # open_log parses a bag directory's metadata.yaml itself (an unusable one is a loss and the
        # storage files are read without it), so the metadata format needs no call of its own.
        with open_log(self.log, max_chunk_bytes=CEILING, max_split_bytes=CEILING) as src:
            for _ in src.messages():
                pass
            _ = list(src.losses), src.read_counts, src.message_count

    def one(self, data: bytes) -> None:
        self.inputs += 1
        self.input.write_bytes(data)
        try:
            self.read()
        except PickevalError:
            pass
        except Exception as err:  # anything else escaping a reader is the bug being looked for
            self.crash(err, data)
        now = time.monotonic()
        if now - self.last_write > 0.5:
            self.write_stats(now)

    def crash(self, err: BaseException, data: bytes) -> None:
        self.crashes += 1
        frames = traceback.extract_tb(err.__traceback__)
        ours = [f for f in frames if "pickeval" in f.filename] or frames
        where = f"{Path(ours[-1].filename).name}:{ours[-1].lineno}" if ours else "?"
        signature = f"{type(err).__name__} at {where}"
        self.signatures[signature] = self.signatures.get(signature, 0) + 1
        if self.signatures[signature] == 1:
            key = hashlib.sha256(signature.encode()).hexdigest()[:12]
            (self.crash_dir / f"{key}.input").write_bytes(data)
            text = "".join(traceback.format_exception(err))
            (self.crash_dir / f"{key}.txt").write_text(f"{signature}\n\n{text}")
            print(f"fuzz {self.fmt}: new crash {signature}", file=sys.stderr, flush=True)

    def write_stats(self, now: float) -> None:
        self.last_write = now
        stats = {
            "format": self.fmt,
            "inputs": self.inputs,
            "seconds": now - self.started,
            # CPU time after the imports: on a shared machine wall time says how busy the others are
            "cpu_seconds": time.process_time() - self.cpu_started,
            "crashes": self.crashes,
            "signatures": self.signatures,
            "max_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        }
        tmp = self.workdir / "stats.json.tmp"
        tmp.write_text(json.dumps(stats, indent=1))
        tmp.replace(self.workdir / "stats.json")


def _bound_address_space() -> int:
    """Limits the address space to its current size plus FUZZ_MEMORY_MB; returns the limit in bytes."""
    with Path("/proc/self/statm").open() as f:
        pages = int(f.read().split()[0])
    limit = pages * resource.getpagesize() + int(os.environ.get("FUZZ_MEMORY_MB", "512")) * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return limit


def main() -> None:
    fmt, workdir = sys.argv[1], Path(sys.argv[2])
    harness = Harness(fmt, workdir)
    limit = _bound_address_space()
    print(f"fuzz {fmt}: address space bounded at {limit / 2**20:.0f} MiB", file=sys.stderr, flush=True)
    atheris.Setup([sys.argv[0], *sys.argv[3:]], harness.one)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
