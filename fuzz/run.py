"""Coverage-guided fuzzing of the log readers: ``make fuzz``.

For each format (mcap, ros1, ros2, metadata; see fuzz/target.py) the seeds are the matching files of the
shared corpus (``../shared/corpus``) and logs simulated here with ``pickeval simulate`` on a small camera
(fuzz/seed-cell.toml). Each format is fuzzed for FUZZ_SECONDS (default 60) in its own process, whose
address space is bounded (FUZZ_MEMORY_MB over its size after the imports, default 512). A process that
libFuzzer ends early (an input that hangs past FUZZ_INPUT_TIMEOUT seconds, default 60: generous, since
a loaded machine slows a read many times over; or a hard crash) counts as a crash, its input is kept,
and fuzzing restarts on the corpus grown so far until the time is spent.
At the end a table gives per format the inputs, inputs per second, inputs per CPU second of the
harness (on a shared machine wall time measures the others' load too), crashes and distinct crash
signatures, and the time 1M inputs would take at the CPU rate on a core of its own; the saved inputs
and tracebacks are under FUZZ_DIR (default /tmp/pickeval-fuzz). Exits 1 when anything crashed.

Usage: python fuzz/run.py [FORMAT ...]
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "fuzz"), str(ROOT)]  # fuzz/ is not a package; this checkout's pickeval
from seeds import REDUCERS  # noqa: E402

CORPUS = ROOT.parent / "shared" / "corpus"
FORMATS = ("mcap", "ros1", "ros2", "metadata")
DONE = re.compile(r"Done (\d+) runs in (\d+) second")


def _env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


SEED_CELL = ROOT / "fuzz" / "seed-cell.toml"
SEED_SCENES = 2


def simulate_seeds(root: Path) -> Path:
    """Two scenes of the small seed cell in each format pickeval writes, under a folder named by the
    seed cell's hash (so an edited seed cell simulates again)."""
    digest = hashlib.sha256(SEED_CELL.read_bytes() + str(SEED_SCENES).encode()).hexdigest()[:12]
    out = root / f"simulated-{digest}"
    pickeval = Path(sys.executable).with_name("pickeval")
    for fmt in ("ros2-mcap", "ros2-sqlite3", "ros1"):
        if (out / fmt).exists():
            continue
        cmd = [str(pickeval), "simulate", "--config", str(SEED_CELL), "--scenes", str(SEED_SCENES)]
        cmd += ["--out", str(out / fmt), "--format", fmt]
        subprocess.run(cmd, check=True, env=_env(), stdout=subprocess.DEVNULL)
    return out


def _corpus_files(pattern: str) -> list[Path]:
    return sorted(p for p in CORPUS.rglob(pattern) if p.is_file()) if CORPUS.is_dir() else []


def _only_dir(root: Path, pattern: str) -> Path:
    (found,) = {p.parent for p in root.rglob(pattern)}
    return found


def prepare(fmt: str, workdir: Path, sim: Path) -> tuple[Path, int]:
    """The working corpus (seeded) and, for the metadata format, the fixed half of the bag."""
    corpus = workdir / "corpus"
    corpus.mkdir(parents=True, exist_ok=True)
    if fmt == "mcap":
        seeds = _corpus_files("*.mcap") + list(sim.rglob("*.mcap"))
    elif fmt == "ros1":
        seeds = _corpus_files("*.bag") + list(sim.rglob("*.bag"))
    elif fmt == "ros2":
        seeds = _corpus_files("*.db3") + list((sim / "ros2-sqlite3").rglob("*.db3"))
    else:
        seeds = _corpus_files("metadata.yaml") + list(sim.rglob("metadata.yaml"))
        shutil.rmtree(workdir / "fixed", ignore_errors=True)
        (workdir / "fixed").mkdir(parents=True)
        for storage in _only_dir(sim / "ros2-mcap", "*.mcap").glob("*.mcap"):
            shutil.copy2(storage, workdir / "fixed" / storage.name)
    # A seed of many messages a topic is fuzzed as its cut (fuzz/seeds.py): the same structure, read
    # 20 to 170 times faster. FUZZ_FULL_SEEDS=1 adds the full files as well.
    reduce = REDUCERS.get(fmt)
    full = os.environ.get("FUZZ_FULL_SEEDS") == "1"
    for i, seed in enumerate(seeds):
        if not seed.stat().st_size:
            continue
        if reduce is not None and reduce(seed, corpus / f"seed-{i:03d}-cut-{seed.name}") and not full:
            continue
        shutil.copy2(seed, corpus / f"seed-{i:03d}-{seed.name}")
    return corpus, len(seeds)


@dataclass(frozen=True)
class FormatRun:
    fmt: str
    inputs: int
    seconds: int
    signatures: tuple[str, ...]  # distinct crashes: exception type and innermost pickeval frame
    ended_early: tuple[str, ...]  # libFuzzer stopped the process: a hang or a hard crash
    peak_mib: float
    cpu_rate: float  # inputs per CPU second of the harness (the processes' own counters)

    @property
    def rate(self) -> float:
        return self.inputs / self.seconds if self.seconds else 0.0


def _libfuzzer_args(fmt: str, workdir: Path, corpus: Path, seconds: int) -> list[str]:
    artifacts = workdir / "artifacts"
    artifacts.mkdir(exist_ok=True)
    return [
        sys.executable,
        str(ROOT / "fuzz" / "target.py"),
        fmt,
        str(workdir),
        str(corpus),
        f"-max_total_time={seconds}",
        f"-timeout={os.environ.get('FUZZ_INPUT_TIMEOUT', '60')}",
        f"-max_len={os.environ.get('FUZZ_MAX_LEN', '131072')}",
        "-rss_limit_mb=0",  # the process bounds its own address space (fuzz/target.py)
        "-print_final_stats=1",
        f"-artifact_prefix={artifacts}/",
        "-close_fd_mask=1",
    ]


def fuzz_one(fmt: str, workdir: Path, corpus: Path, seconds: int) -> FormatRun:
    deadline = time.monotonic() + seconds
    inputs = 0
    counted, cpu, peak = 0, 0.0, 0.0
    ended_early: list[str] = []
    while (left := int(deadline - time.monotonic())) >= 1:
        log = workdir / f"libfuzzer-{len(ended_early)}.log"
        with log.open("w") as out:
            args = _libfuzzer_args(fmt, workdir, corpus, left)
            proc = subprocess.run(args, env=_env(), stdout=out, stderr=subprocess.STDOUT, check=False)
        text = log.read_text(errors="replace")
        done = DONE.search(text)
        stats = _stats(workdir)
        inputs += int(done.group(1)) if done else int(stats.get("inputs", 0))
        counted += int(stats.get("inputs", 0))
        cpu += float(stats.get("cpu_seconds", 0.0))
        peak = max(peak, float(stats.get("max_rss_mib", 0.0)))
        (workdir / "stats.json").unlink(missing_ok=True)
        for line in text.splitlines():
            if line.startswith(f"fuzz {fmt}: new crash"):
                print(line, flush=True)
        if proc.returncode != 0:
            lines = text.splitlines()
            reason = next(
                (ln.strip() for ln in lines if "ERROR: libFuzzer" in ln or "==ERROR" in ln), str(log)
            )
            ended_early.append(f"exit {proc.returncode}: {reason}")
            print(f"fuzz {fmt}: the process ended early ({ended_early[-1]}); restarting", flush=True)
    signatures = tuple(p.read_text().splitlines()[0] for p in sorted((workdir / "crashes").glob("*.txt")))
    cpu_rate = counted / cpu if cpu else 0.0
    return FormatRun(fmt, inputs, seconds, signatures, tuple(ended_early), peak, cpu_rate)


def _stats(workdir: Path) -> dict[str, Any]:
    path = workdir / "stats.json"
    return dict(json.loads(path.read_text())) if path.exists() else {}


def table(runs: list[FormatRun]) -> str:
    head = ("format", "inputs", "inputs/s", "per CPU s", "crashes", "ended early", "peak MiB", "1M on 1 core")
    rows = [f"{head[0]:<9} " + " ".join(f"{h:>12}" for h in head[1:])]
    for r in runs:
        million = f"{1e6 / r.cpu_rate / 3600:.1f} h" if r.cpu_rate else "-"
        cells = (
            r.inputs,
            f"{r.rate:.1f}",
            f"{r.cpu_rate:.1f}",
            len(r.signatures),
            len(r.ended_early),
            f"{r.peak_mib:.0f}",
            million,
        )
        rows.append(f"{r.fmt:<9} " + " ".join(f"{c:>12}" for c in cells))
    return "\n".join(rows)


def main(argv: list[str]) -> int:
    formats = argv or list(FORMATS)
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        print(f"fuzz: unknown format {unknown[0]!r}; choose from {', '.join(FORMATS)}", file=sys.stderr)
        return 2
    seconds = int(os.environ.get("FUZZ_SECONDS", "60"))
    root = Path(os.environ.get("FUZZ_DIR", "/tmp/pickeval-fuzz"))
    if not CORPUS.is_dir():
        print(f"fuzz: {CORPUS} not found: only simulated logs seed the fuzzer", file=sys.stderr)
    sim = simulate_seeds(root)
    runs = []
    for fmt in formats:
        workdir = root / fmt
        shutil.rmtree(workdir / "crashes", ignore_errors=True)
        (workdir / "stats.json").unlink(missing_ok=True)
        corpus, n_seeds = prepare(fmt, workdir, sim)
        print(f"fuzz {fmt}: {n_seeds} seeds, {seconds} s", flush=True)
        runs.append(fuzz_one(fmt, workdir, corpus, seconds))
    print()
    print(table(runs))
    for r in runs:
        for signature in r.signatures:
            print(f"crash {r.fmt}: {signature} (input and traceback under {root / r.fmt / 'crashes'})")
        for reason in r.ended_early:
            print(f"ended early {r.fmt}: {reason} (input under {root / r.fmt / 'artifacts'})")
    return 1 if any(r.signatures or r.ended_early for r in runs) else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
