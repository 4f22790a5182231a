"""What one source's commit costs, where its time goes, before and after, in one run.

    python bench/lake_commit.py                       # this tree against `main`, 200 sources each
    python bench/lake_commit.py --baseline HEAD~3     # against another commit
    python bench/lake_commit.py --sources 300 --no-baseline

A source is committed as an ingest commits it (`bench/lake_snapshot.py`'s `commit_source`: one small
part file in each of 6 tables and its manifest row, in one lake transaction; every 10th source
replaces an earlier one). The first half of the sources build the lake; the commits of the second
half are timed, and each is split into where its time went: delta-rs's commit
(``create_write_transaction``), bringing a cached table up to date (``update_incremental``),
opening a table at a version (``DeltaTable(...)``), fsyncs, and the rest (the manifest file, the
pending note, Python). The baseline is the same script run on the files of ``--baseline`` (a
``git archive`` of it in a temporary folder), in a process of its own, right before this tree's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
PHASES = ("delta commit", "table update", "table open", "fsync")


def _timed(owner: Any, name: str, phase: str, spent: dict[str, float], calls: dict[str, int]) -> None:
    """Wrap ``owner.name`` so that its wall time adds to ``spent[phase]``."""
    original = getattr(owner, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        started = time.perf_counter()
        try:
            return original(*args, **kwargs)
        finally:
            spent[phase] += time.perf_counter() - started
            calls[phase] += 1

    setattr(owner, name, wrapper)


def measure(sources: int) -> dict[str, Any]:
    """Build a lake of ``sources // 2`` sources, then time the commits of as many more."""
    import deltalake

    sys.path.insert(0, str(HERE))
    from lake_snapshot import commit_source

    from pickeval.lake import Lake

    spent: dict[str, float] = defaultdict(float)
    calls: dict[str, int] = defaultdict(int)
    _timed(deltalake.DeltaTable, "create_write_transaction", "delta commit", spent, calls)
    _timed(deltalake.DeltaTable, "update_incremental", "table update", spent, calls)
    _timed(deltalake.DeltaTable, "__init__", "table open", spent, calls)
    _timed(os, "fsync", "fsync", spent, calls)
    with tempfile.TemporaryDirectory() as tmp:
        lake = Lake(Path(tmp) / "lake", create=True)
        half = sources // 2
        for i in range(half):
            commit_source(lake, i, f"{i - 5:064x}" if i % 10 == 9 else None)
        per_commit: list[dict[str, float]] = []
        before: dict[str, float] = {}
        counted: dict[str, int] = {}

        def written() -> None:  # the part files are written: the transaction's share starts
            before.update(spent)
            counted.update(calls)

        for i in range(half, sources):
            replaces = f"{i - 5:064x}" if i % 10 == 9 else None
            total = commit_source(lake, i, replaces, written=written)
            row = {"total": total}
            for phase in PHASES:
                row[phase] = spent[phase] - before.get(phase, 0.0)
                row[f"{phase} calls"] = calls[phase] - counted.get(phase, 0)
            per_commit.append(row)
    return {"commits": per_commit}


def summary(result: dict[str, Any]) -> dict[str, float]:
    rows = result["commits"]
    out = {"median ms": statistics.median(r["total"] for r in rows) * 1000}
    out["p90 ms"] = sorted(r["total"] for r in rows)[int(len(rows) * 0.9)] * 1000
    for phase in PHASES:
        out[f"{phase} ms"] = statistics.median(r[phase] for r in rows) * 1000
        out[f"{phase} calls"] = statistics.median(r[f"{phase} calls"] for r in rows)
    phases = sum(out[f"{p} ms"] for p in PHASES)
    out["rest ms"] = max(0.0, out["median ms"] - phases)
    return out


def _run(tree: Path, sources: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    script = tree / "bench" / "lake_commit.py"
    if not script.is_file():  # a baseline older than this bench: run this script on its package
        script = Path(__file__).resolve()
    done = subprocess.run(
        [sys.executable, str(script), "--child", "--sources", str(sources)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
        cwd=tree,
    )
    measured: dict[str, float] = json.loads(done.stdout.splitlines()[-1])
    return measured


def _baseline_tree(ref: str, folder: Path) -> Path:
    archive = subprocess.run(["git", "archive", ref], cwd=HERE.parent, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(folder)], input=archive.stdout, check=True)
    (folder / "bench").mkdir(exist_ok=True)
    for name in ("lake_snapshot.py", "lake_commit.py"):  # the same workload on both sides
        (folder / "bench" / name).write_bytes((HERE / name).read_bytes())
    return folder


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sources", type=int, default=200)
    parser.add_argument("--baseline", default="main", help="The git commit to compare against.")
    parser.add_argument("--no-baseline", action="store_true")
    parser.add_argument("--rounds", type=int, default=3, help="Runs of each side, alternating.")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(summary(measure(args.sources))))
        return
    runs: dict[str, list[dict[str, float]]] = defaultdict(list)
    load = []
    with tempfile.TemporaryDirectory() as tmp:
        trees = {"after (this tree)": HERE.parent}
        if not args.no_baseline:
            trees = {f"before ({args.baseline})": _baseline_tree(args.baseline, Path(tmp)), **trees}
        for _ in range(args.rounds):  # alternating, so that a change of the machine's load hits both
            for name, tree in trees.items():
                load.append(os.getloadavg()[0])
                runs[name].append(_run(tree, args.sources))
    print(
        f"one source's commit (6 tables + manifest), {args.sources - args.sources // 2} commits timed "
        f"on a lake of {args.sources // 2}-{args.sources} sources, {args.rounds} rounds (median of their "
        f"medians); load {min(load):.1f}-{max(load):.1f}"
    )
    names = list(runs)
    print(f"{'':<22}" + "".join(f"{n:>22}" for n in names))
    keys = ["median ms", "p90 ms", *(k for p in PHASES for k in (f"{p} ms", f"{p} calls")), "rest ms"]
    for key in keys:
        cells = [statistics.median(r[key] for r in runs[n]) for n in names]
        print(f"{key:<22}" + "".join(f"{c:>22.1f}" for c in cells))


if __name__ == "__main__":
    main()
