"""The closed loop beside the one-step truth: what a target's picks really give, from the same seed.

For each target (the picker, the oracle, and with ``--checkpoint`` a shallow model), three rates of
success and of each costly failure code:

  one-step   on the scenes of a logging run of seed S (``--policy``, default epsilon-greedy 0.3, with the
             cell's per-candidate truth), the mean over scenes of the outcome probability of the candidate
             the target would have chosen: what an off-policy estimate from that log aims at;
  loop p     the target as the picker from seed S (the closed loop): the mean outcome probability of the
             candidates it executed, on the tote states its own picks left behind;
  loop obs   the share of the closed loop's picks with that outcome (95 % Wilson interval).

One-step and loop p differ where the target leaves other items behind than the logging policy does
(the tote a policy leaves is part of what it achieves); loop p and loop obs differ by sampling only.

    python bench/closed_loop_rates.py [--scenes 200] [--seed 0] [--checkpoint CKPT]
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np
from rich.console import Console
from rich.table import Table

from pickeval.loop import load_policy
from pickeval.schemas.outcomes import Outcome
from pickeval.sim.cell import PickCell, Scene, scene_view
from pickeval.sim.config import CellConfig, load_cell_config

RATES = (Outcome.SUCCESS, Outcome.MULTIPICK, Outcome.MISPICK, Outcome.AMNESTY)


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return centre - half, centre + half


def one_step(target: str, logged: list[Scene], config: CellConfig) -> np.ndarray:
    """Mean outcome probabilities of the target's choice over the logging run's scenes (a no pick counts
    nothing: those scenes are left out)."""
    policy = load_policy(target)
    chosen = []
    for scene in logged:
        if not scene.candidates or scene.candidate_truth is None:
            continue
        view = scene_view(scene, config, truth=scene.candidate_truth if policy.reads_truth else None)
        choice = policy.choose(view, np.random.default_rng(0))
        if choice is not None:
            chosen.append(scene.candidate_truth.probabilities[choice.candidate.index])
    return np.mean(chosen, axis=0) if chosen else np.full(len(Outcome), np.nan)


def closed_loop(target: str, config: CellConfig, scenes: int) -> tuple[np.ndarray, dict[Outcome, int], int]:
    cell = PickCell(replace(config, candidate_truth=False), policy=load_policy(target))
    expected, counts, picks = [], dict.fromkeys(Outcome, 0), 0
    for scene in cell.run(scenes):
        if scene.physics is None or scene.outcome is None:
            continue
        picks += 1
        counts[scene.outcome] += 1
        expected.append([scene.physics.probabilities[o] for o in Outcome])
    return np.mean(expected, axis=0), counts, picks


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", default="item-cell.toml")
    parser.add_argument("--policy", default="epsilon-greedy", help="the logging run's policy")
    parser.add_argument("--epsilon", type=float, default=0.3)
    parser.add_argument("--checkpoint", action="append", default=[], help="a shallow checkpoint folder")
    args = parser.parse_args()
    base = replace(load_cell_config(args.config), seed=args.seed)
    logging = replace(base, policy=args.policy, policy_epsilon=args.epsilon, candidate_truth=True)
    start = time.perf_counter()
    logged = list(PickCell(logging, render_colour=False).run(args.scenes))
    console = Console(width=120)
    table = Table(title=f"{args.config}, seed {args.seed}, {args.scenes} scenes; logging run: {args.policy}")
    for column in ("target", "picks", "rate", "one-step", "loop p", "loop obs (95 %)"):
        table.add_column(column, justify="left" if column in ("target", "rate") else "right")
    for target in ["picker", "oracle", *args.checkpoint]:
        truth = one_step(target, logged, logging)
        expected, counts, picks = closed_loop(target, base, args.scenes)
        for rate in RATES:
            low, high = wilson(counts[rate], picks)
            observed = counts[rate] / picks if picks else math.nan
            table.add_row(
                load_policy(target).name if rate is RATES[0] else "",
                str(picks) if rate is RATES[0] else "",
                rate.code_name,
                f"{truth[rate]:.3f}",
                f"{expected[rate]:.3f}",
                f"{observed:.3f} ({low:.3f}-{high:.3f})",
            )
    console.print(table)
    console.print(f"{time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
