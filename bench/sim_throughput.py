"""Throughput of the synthetic cell: scenes/s and MB/s written, on one core.

Measured in one run, so the ratios compare like with like:
  (a) scene:  render + segment + pick + physics, no log         (the cell alone)
  (b) write:  the same scenes' messages serialised and written   (rosbags' writer alone, scenes pre-built)
  (c) full:   (a) and (b) together, as ``pickeval simulate`` runs
Goal: (c) at least 20 scenes/s at 612x512.

    python bench/sim_throughput.py [--scenes 60] [--format ros2-mcap]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import cv2
from rich.console import Console
from rich.table import Table

from pickeval.sim.cell import PickCell
from pickeval.sim.config import load_cell_config
from pickeval.sim.logwriter import FORMATS, write_cell_log


def _size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=60)
    parser.add_argument("--config", default="item-cell.toml")
    parser.add_argument("--format", dest="formats", action="append", choices=FORMATS)
    args = parser.parse_args()
    formats = args.formats or ["ros2-mcap"]
    cfg = load_cell_config(args.config)
    cv2.setNumThreads(1)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core, as the goal is stated

    t0, c0 = time.perf_counter(), time.process_time()
    scenes = list(PickCell(cfg).run(args.scenes))
    t_scene, c_scene = time.perf_counter() - t0, time.process_time() - c0

    table = Table(
        title=f"synthetic cell, {args.scenes} scenes of {cfg.camera.width}x{cfg.camera.height}, 1 core"
    )
    # CPU seconds beside wall seconds: on a shared machine the CPU figure is the one that compares.
    for col in ("step", "format", "s", "cpu s", "scenes/s", "cpu scenes/s", "MB/s", "ratio"):
        table.add_column(col, justify="left" if col in ("step", "format") else "right")
    table.add_row(
        "(a) scene",
        "-",
        f"{t_scene:.2f}",
        f"{c_scene:.2f}",
        f"{args.scenes / t_scene:.1f}",
        f"{args.scenes / c_scene:.1f}",
        "-",
        "1.00",
    )
    with tempfile.TemporaryDirectory() as tmp:
        for fmt in formats:
            out = Path(tmp) / f"write-{fmt}"
            t0, c0 = time.perf_counter(), time.process_time()
            write_cell_log(iter(scenes), out, config=cfg, fmt=fmt)
            t_write, c_write = time.perf_counter() - t0, time.process_time() - c0
            mb = _size(out) / 1e6
            table.add_row(
                "(b) write",
                fmt,
                f"{t_write:.2f}",
                f"{c_write:.2f}",
                f"{args.scenes / t_write:.1f}",
                f"{args.scenes / c_write:.1f}",
                f"{mb / t_write:.0f}",
                f"{c_write / c_scene:.2f}",
            )
            out = Path(tmp) / f"full-{fmt}"
            t0, c0 = time.perf_counter(), time.process_time()
            write_cell_log(PickCell(cfg).run(args.scenes), out, config=cfg, fmt=fmt)
            t_full, c_full = time.perf_counter() - t0, time.process_time() - c0
            table.add_row(
                "(c) full",
                fmt,
                f"{t_full:.2f}",
                f"{c_full:.2f}",
                f"{args.scenes / t_full:.1f}",
                f"{args.scenes / c_full:.1f}",
                f"{_size(out) / 1e6 / t_full:.0f}",
                f"{c_full / c_scene:.2f}",
            )
            shutil.rmtree(out)
    Console().print(table)
    print("ratio: CPU time of the step over (a); goal for (c): >= 20 scenes/s on one core")


if __name__ == "__main__":
    main()
