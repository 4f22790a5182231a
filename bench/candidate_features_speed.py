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
Run: ``python bench/candidate_features_speed.py [--scenes 200] [--lake LAKE] [--repeat 2]``.
"""

from __future__ import annotations

import argparse
import os
import shutil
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--lake", type=Path, help="time this lake (a copy of it) instead of simulating one")
    parser.add_argument("--repeat", type=int, default=2)
    args = parser.parse_args()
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
    cpu_ratio = cpu_cand_rate / cpu_pick_rate
    print(f"ratio candidates/s over picks/s: {cand_rate / pick_rate:.2f} (per CPU second: {cpu_ratio:.2f})")
    # Per core: the CPU seconds, which a shared machine inflates less than the wall time.
    verdict = "met" if cpu_cand_rate >= GOAL else "not met"
    load = f"load average {load_before:.1f} -> {load_after:.1f}"
    print(f"goal {GOAL:.0f} candidates/s per core: {verdict}; {load}")


if __name__ == "__main__":
    main()
