"""Candidate features per second on one core, against the per-pick ``features`` path in the same run.

Simulates ``--scenes`` scenes of ``item-cell`` (about 20 logged candidates a scene) and ingests them,
or takes ``--lake`` as it is, then times on one core (``workers = 1``, OpenCV on one thread), end to
end (planning, reading, decoding, computing, writing):

1. the per-pick path: ``compute_features(force=True)`` without crops, the executed picks' features
   (one pick a scene: each pick pays its scene's decode and context) -> picks/s;
2. the candidate path: ``compute_candidate_features(force=True)``, every candidate of every scene,
   the scene's work shared by its candidates -> candidates/s.

Rates are given per wall second and per CPU second of this process (one worker runs in it); the goal
is judged per CPU second, which a shared machine inflates less than the wall time.

Each runs ``--repeat`` times and the fastest counts (the machine may be shared); the load average
before and after says whether it was. The ratio candidates/s over picks/s is what sharing a scene's
work buys, and it holds on a loaded machine where the absolute rates do not. The goal: 2,000
candidates/s per core.

``--against TREE`` times another pickeval source tree's candidate path too (a baseline: ``git worktree
add /tmp/base main``), on the same lake in the same run: each repeat runs this tree's and then that
tree's, each in a fresh process of its own, so both meet the same load.
Run: ``python bench/candidate_features_speed.py [--scenes 200] [--lake LAKE] [--repeat 2] [--against TREE]``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from pickeval.features import FeatureConfig, compute_features
from pickeval.features.candidates import compute_candidate_features
from pickeval.ingest.pipeline import IngestOptions, ingest
from pickeval.lake import Lake
from pickeval.sim.config import load_cell_config
from pickeval.sim.fleet import fleet_configs, simulate

if TYPE_CHECKING:
    from collections.abc import Callable

GOAL = 2000.0  # candidates/s per core
CONFIG = FeatureConfig(compute_crops=False, workers=1)
HERE = Path(__file__).resolve().parents[1]  # this pickeval source tree


def build(root: Path, scenes: int) -> Path:
    configs = fleet_configs([load_cell_config("item-cell.toml")], cells=1)
    simulate(configs, root / "logs", scenes=scenes)
    ingest([root / "logs"], root / "lake", options=IngestOptions(workers=1))
    return root / "lake"


def fastest(run: Callable[[], int], repeat: int) -> tuple[float, float, int]:
    """The shortest wall time and CPU time of ``repeat`` calls of ``run`` (one worker: all of it in
    this process) and the rows its last call computed."""
    best, best_cpu, rows = float("inf"), float("inf"), 0
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        rows = run()
        best = min(best, time.perf_counter() - start)
        best_cpu = min(best_cpu, time.process_time() - start_cpu)
    return best, best_cpu, rows


def time_candidates_once(lake: Path) -> None:
    """The candidate path once on ``lake`` (forced), in this process: JSON rows, wall and CPU seconds."""
    start, start_cpu = time.perf_counter(), time.process_time()
    rows = compute_candidate_features(lake, CONFIG, force=True).result.rows
    wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
    print(json.dumps({"rows": rows, "wall": wall, "cpu": cpu}))


def time_trees(lake: Path, trees: list[Path], repeat: int) -> list[tuple[float, float, int]]:
    """For each source tree, the shortest wall and CPU seconds of ``repeat`` runs of its candidate
    path on ``lake``, each run a fresh process of that tree, the trees taking turns."""
    best = [(float("inf"), float("inf"), 0) for _ in trees]
    for _ in range(repeat):
        for k, tree in enumerate(trees):
            env = {**os.environ, "PYTHONPATH": str(tree)}
            command = [sys.executable, str(Path(__file__).resolve()), "--time-candidates", str(lake)]
            done = subprocess.run(command, env=env, cwd=tree, capture_output=True, text=True, check=True)
            run = json.loads(done.stdout.strip().splitlines()[-1])
            wall, cpu, _ = best[k]
            best[k] = (min(wall, run["wall"]), min(cpu, run["cpu"]), int(run["rows"]))
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--lake", type=Path, help="time this lake (a copy of it) instead of simulating one")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--against", type=Path, help="a baseline pickeval source tree, timed in the same run")
    parser.add_argument("--time-candidates", type=Path, help=argparse.SUPPRESS)  # one run, for --against
    args = parser.parse_args()
    if args.time_candidates is not None:
        time_candidates_once(args.time_candidates)
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.lake is not None:
            lake = Path(shutil.copytree(args.lake, root / "lake"))
        else:
            print(f"simulating {args.scenes} scenes of item-cell ...", flush=True)
            lake = build(root, args.scenes)
        store = Lake(lake)
        scenes = store.table("scenes", columns=["scene_id"]).num_rows
        candidates = store.table("candidates", columns=["scene_id"]).num_rows
        load_before = os.getloadavg()[0]
        pick_s, pick_cpu, picks = fastest(
            lambda: compute_features(lake, CONFIG, force=True).result.features, args.repeat
        )
        cand_s, cand_cpu, computed = fastest(
            lambda: compute_candidate_features(lake, CONFIG, force=True).result.rows, args.repeat
        )
        trees = time_trees(lake, [HERE, args.against], args.repeat) if args.against is not None else []
        load_after = os.getloadavg()[0]
    pick_rate, cand_rate = picks / pick_s, computed / cand_s
    print(f"lake: {scenes} scenes, {candidates} candidates ({candidates / max(scenes, 1):.1f} a scene)")
    cpu_pick_rate, cpu_cand_rate = picks / pick_cpu, computed / cand_cpu
    print(
        f"per-pick features path: {picks} picks in {pick_s:.2f} s = {pick_rate:.0f} picks/s "
        f"({pick_cpu:.2f} CPU s: {cpu_pick_rate:.0f} picks per CPU second)"
    )
    print(
        f"candidate features:     {computed} candidates in {cand_s:.2f} s = {cand_rate:.0f} candidates/s "
        f"({cand_cpu:.2f} CPU s: {cpu_cand_rate:.0f} candidates per CPU second)"
    )
    for (wall, cpu, rows), tree in zip(trees, [HERE, args.against], strict=False):
        print(
            f"candidate features, {tree} in a process of its own: {rows} in {wall:.2f} s = "
            f"{rows / wall:.0f} candidates/s ({cpu:.2f} CPU s: {rows / cpu:.0f} candidates per CPU second)"
        )
    if trees:
        print(f"this tree against {args.against}: {trees[1][1] / trees[0][1]:.2f}x per CPU second")
    cpu_ratio = cpu_cand_rate / cpu_pick_rate
    print(f"ratio candidates/s over picks/s: {cand_rate / pick_rate:.2f} (per CPU second: {cpu_ratio:.2f})")
    # Per core: the CPU seconds, which a shared machine inflates less than the wall time.
    verdict = "met" if cpu_cand_rate >= GOAL else "not met"
    load = f"load average {load_before:.1f} -> {load_after:.1f}"
    print(f"goal {GOAL:.0f} candidates/s per core: {verdict}; {load}")


if __name__ == "__main__":
    main()
