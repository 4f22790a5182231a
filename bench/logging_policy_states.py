"""Why the picker's one-step truth depends on the log it is read from: the tote states a logging
policy leaves behind.

An off-policy estimate of a target is of the target's choices in the scenes of the log. Those scenes
are the tote states the logging policy's own picks left, so the quantity estimated (the one-step
truth: the mean over the log's scenes of the cell's success probability of the candidate the target
would choose) is a property of the log as well as of the target. This script runs, for each seed,
one log under uniform exploration and one under epsilon-greedy around the picker (the same seed: the
same totes and first scene), each with the cell's per-candidate truth, and for the picker as the
target sets beside each other, per log:

- the one-step truth of the picker's choices (its score's argmax);
- items a scene, and *traps* a scene: items whose best-scored candidate has a success probability
  below ``TRAP``;
- how often the picker's choice is a trap, and how often given that the scene holds one.

The paired difference (uniform minus epsilon-greedy) of the one-step truth is summarised over the
seeds (mean, standard deviation, standard error).

    python bench/logging_policy_states.py [--seeds 11,12,13,14,15,16] [--scenes 360]
        [--epsilon 0.1] [--work DIR] [--out table.md]

Every step is a `pickeval` command (``simulate --candidate-truth``, ``ingest``) run in this
process; the table is read back from each lake's ``candidates`` and ``candidate_truth`` tables.
Settings are the constants below and the command line, fixed before a run.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import duckdb
from typer.main import get_command

from pickeval.cli import app
from pickeval.lake import Lake

if TYPE_CHECKING:
    from collections.abc import Sequence

CELL = "item-cell.toml"
TRAP = 0.5
"""A candidate the cell gives a success probability below this is a trap."""

_STATES_SQL = f"""
WITH item AS (
    SELECT c.scene_id, c.target_instance_id,
           arg_max(t.p_success, c.score) AS truth_of_best_scored, max(c.score) AS best_score
    FROM candidates c JOIN candidate_truth t USING (scene_id, candidate_index)
    GROUP BY c.scene_id, c.target_instance_id
), scene AS (
    SELECT scene_id, count(*) AS items, sum((truth_of_best_scored < {TRAP})::INT) AS traps,
           arg_max(truth_of_best_scored, best_score) AS picker_truth
    FROM item GROUP BY scene_id
)
SELECT count(*), avg(picker_truth), avg(items), avg(traps),
       avg((picker_truth < {TRAP})::INT),
       avg(CASE WHEN traps > 0 THEN (picker_truth < {TRAP})::INT END),
       avg((p.outcome_code = 'success')::INT)
FROM scene JOIN picks p USING (scene_id)
"""


@dataclass(frozen=True)
class LogStates:
    """What one log's scenes hold for the picker as the target."""

    scenes: int
    picker_truth: float
    items: float
    traps: float
    picker_takes_trap: float
    picker_takes_trap_when_present: float
    logged_success: float


def log_states(lake: Path) -> LogStates:
    """The picker's one-step truth and the traps of the scenes of ``lake`` (one row per picked scene)."""
    opened = Lake(lake)
    con = duckdb.connect()
    for table in ("candidates", "candidate_truth"):
        con.register(table, opened.table(table))
    con.register("picks", opened.table("picks", columns=["scene_id", "outcome_code"]))
    row = con.execute(_STATES_SQL).fetchone()
    assert row is not None
    truth, items, traps, takes, takes_when_present, success = (
        float(v) if v is not None else math.nan for v in row[1:]
    )
    return LogStates(int(row[0]), truth, items, traps, takes, takes_when_present, success)


def run_log(work: Path, name: str, scenes: int, seed: int, policy: Sequence[str]) -> Path:
    """Simulate ``scenes`` under ``policy`` with the per-candidate truth, ingest them; the lake."""
    logs, lake = work / name / "logs", work / name / "lake"
    for args in (
        ["simulate", "--config", CELL, "--scenes", str(scenes), "--out", str(logs), "--seed", str(seed),
         *policy, "--candidate-truth"],
        ["ingest", str(logs), "--lake", str(lake), "--workers", "1"],
    ):  # fmt: skip
        code = get_command(app).main(args=args, prog_name="pickeval", standalone_mode=False)
        if code not in (None, 0):
            sys.exit(f"pickeval {' '.join(args)}: exit {code}")
    return lake


def table(rows: dict[tuple[int, str], LogStates]) -> list[str]:
    head = ["seed", "log", "scenes", "logged success", "items a scene", "traps a scene",
            "picker one-step truth", "picker's choice a trap", "... when a trap is there"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (seed, log), s in rows.items():
        counts = [f"{s.logged_success:.3f}", f"{s.items:.2f}", f"{s.traps:.2f}", f"{s.picker_truth:.3f}"]
        shares = [f"{s.picker_takes_trap:.3f}", f"{s.picker_takes_trap_when_present:.3f}"]
        cells = [str(seed), log, str(s.scenes), *counts, *shares]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def paired_summary(differences: Sequence[float]) -> str:
    """Mean, standard deviation and standard error of the per-seed differences."""
    n = len(differences)
    mean = sum(differences) / n
    sd = math.sqrt(sum((d - mean) ** 2 for d in differences) / (n - 1)) if n > 1 else math.nan
    shown = ", ".join(f"{d:+.3f}" for d in differences)
    return (
        f"uniform minus epsilon-greedy, the picker's one-step truth per seed: {shown}; "
        f"mean {mean:+.3f}, sd {sd:.3f}, standard error {sd / math.sqrt(n):.3f} over {n} seeds"
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seeds", default="11,12,13,14,15,16", help="Seeds, comma-separated.")
    parser.add_argument("--scenes", type=int, default=360, help="Scenes of each log.")
    parser.add_argument("--epsilon", type=float, default=0.1, help="The epsilon-greedy log's epsilon.")
    parser.add_argument(
        "--work", type=Path, default=Path("logging-policy-states"), help="New folder for the lakes."
    )
    parser.add_argument("--out", type=Path, default=None, help="Write the Markdown table here too.")
    args = parser.parse_args(argv)
    seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    if args.work.exists() and any(args.work.iterdir()):
        parser.error(f"--work {args.work}: not empty; name a new folder (the script makes its own lakes)")
    logs = {
        "uniform": ("--policy", "uniform"),
        f"epsilon-greedy {args.epsilon:g}": ("--policy", "epsilon-greedy", "--epsilon", str(args.epsilon)),
    }
    started = time.perf_counter()
    rows: dict[tuple[int, str], LogStates] = {}
    for seed in seeds:
        for k, (log, policy) in enumerate(logs.items()):
            rows[(seed, log)] = log_states(run_log(args.work, f"{k}-{seed}", args.scenes, seed, policy))
    uniform, greedy = logs
    differences = [rows[(s, uniform)].picker_truth - rows[(s, greedy)].picker_truth for s in seeds]
    lines = [
        *table(rows),
        "",
        paired_summary(differences),
        "",
        f"`{CELL}`, {args.scenes} scenes a log, trap: a best-scored candidate of success probability below "
        f"{TRAP}; {time.perf_counter() - started:.0f} s in all.",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
