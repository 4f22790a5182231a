"""Speed of the off-policy estimators on 1M logged scenes with 20 candidates each.

    python bench/off_policy_speed.py [--scenes 1000000] [--candidates 20] [--tote 20] [--replicates 1000]

The log is epsilon-greedy (epsilon 0.3) around a noisy picker score; the target is the argmax of a
model's score; consecutive ``--tote`` scenes share a tote (the groups of the block bootstrap). Each
estimator runs alone (its own call, validation and bootstrap included), then all six in one call
(one shared bootstrap: what a caller estimating every estimator does). The baseline, measured in the
same run, is the plain mean of the logged rewards.

Goal: all six estimators with ``--replicates`` bootstrap replicates under 10 s.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics import ESTIMATORS, argmax_target, off_policy_estimates

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

EPSILON = 0.3


def synthesise(
    n_scenes: int, n_candidates: int, tote: int, seed: int = 0
) -> tuple[dict[str, NDArray[np.generic]], float]:
    """The estimators' arrays and the target's one-step truth."""
    rng = np.random.default_rng(seed)
    offsets = np.arange(n_scenes + 1, dtype=np.int64) * n_candidates
    tote_effect = rng.normal(0.0, 0.8, n_scenes // tote + 1)[np.arange(n_scenes) // tote]
    logit = rng.normal(1.0, 1.0, (n_scenes, n_candidates)) + tote_effect[:, np.newaxis]
    p_success = 1.0 / (1.0 + np.exp(-logit))
    greedy = np.argmax(logit + rng.normal(0.0, 1.5, logit.shape), axis=1)
    explore = rng.random(n_scenes) < EPSILON
    logged = np.where(explore, rng.integers(0, n_candidates, n_scenes), greedy)
    propensity = EPSILON / n_candidates + (1.0 - EPSILON) * (logged == greedy)
    reward = (rng.random(n_scenes) < p_success[np.arange(n_scenes), logged]).astype(np.float64)
    model = np.clip(p_success + rng.normal(0.0, 0.1, logit.shape), 0.0, 1.0).ravel()
    target = argmax_target(model, offsets)
    truth = float(np.sum(target * p_success.ravel()) / n_scenes)
    arrays: dict[str, NDArray[np.generic]] = {
        "offsets": offsets,
        "logged": logged,
        "propensity": propensity,
        "reward": reward,
        "target": target,
        "model": model,
        "groups": np.arange(n_scenes) // tote,
    }
    return arrays, truth


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=1_000_000)
    parser.add_argument("--candidates", type=int, default=20)
    parser.add_argument("--tote", type=int, default=20, help="consecutive scenes per tote")
    parser.add_argument("--replicates", type=int, default=1000)
    args = parser.parse_args()
    data, truth = synthesise(args.scenes, args.candidates, args.tote)
    print(
        f"{args.scenes:,} scenes x {args.candidates} candidates, {args.scenes // args.tote:,} totes, "
        f"epsilon {EPSILON}, {args.replicates} replicates, {os.cpu_count()} CPUs visible, "
        f"load {os.getloadavg()[0]:.2f}; target one-step truth {truth:.4f}"
    )

    def run(estimators: tuple[str, ...]) -> Callable[[], object]:
        return lambda: off_policy_estimates(
            data["offsets"],
            data["logged"],
            data["propensity"],
            data["reward"],
            data["target"],
            groups=data["groups"],
            reward_model=data["model"],
            estimators=estimators,
            switch_tau=10.0,
            shrinkage_lambda=10.0,
            n_replicates=args.replicates,
            seed=1,
        )

    rows: list[tuple[str, float, float]] = []

    def timed(label: str, step: Callable[[], object]) -> object:
        start, start_cpu = time.perf_counter(), time.process_time()
        result = step()
        rows.append((label, time.perf_counter() - start, time.process_time() - start_cpu))
        return result

    reward = data["reward"].astype(np.float64)
    timed("baseline: plain mean of the logged rewards", lambda: float(np.mean(reward)))
    for name in ESTIMATORS:
        timed(name, run((name,)))
    every = timed("all six estimators, one call", run(ESTIMATORS))

    print(f"\n{'estimator':<44} {'estimate':>9} {'low':>8} {'high':>8} {'ESS':>9} {'matches':>8}")
    for e in every.estimates:  # type: ignore[attr-defined]
        print(
            f"{e.estimator:<44} {e.estimate:9.4f} {e.low:8.4f} {e.high:8.4f} "
            f"{e.effective_sample_size:9.0f} {e.matches:8d}"
        )
    print(f"\n{'step':<44} {'seconds':>9} {'cpu s':>9} {'x mean':>9}")
    baseline = rows[0][1]
    for label, seconds, cpu in rows:
        print(f"{label:<44} {seconds:9.3f} {cpu:9.3f} {seconds / baseline:9.0f}")
    total = rows[-1][1]
    print(f"\nall six estimators with {args.replicates} replicates: {total:.2f} s (goal < 10 s)")


if __name__ == "__main__":
    main()
