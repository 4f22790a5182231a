"""Speed of the evaluation metrics on 1M synthetic predictions from 100k scenes.

    python bench/evaluate_speed.py [--picks 1000000] [--scenes 100000] [--replicates 1000]

Steps (picks of a scene share a scene effect in both the outcome and the scores):

1. ROC AUC of a model and of a baseline, and DeLong's paired test of the two;
2. scene bootstrap of the AUC difference (paired: same drawn scenes for both), ``--replicates``;
3. failure breakdown of model vs baseline on a 20-point acceptance grid, with bootstrap intervals;
4. for comparison, scikit-learn's ``roc_auc_score`` in a Python loop over the same scene-bootstrap
   replicates (gathering the picks of the drawn scenes, then two AUCs per replicate). It runs only
   ``--sklearn-replicates`` (default 20) replicates and the time is extrapolated to ``--replicates``.

Goal: steps 1-3 under 10 s on 2 cores, and step 2 at least 20x faster than step 4.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from sklearn.metrics import roc_auc_score as sklearn_roc_auc_score

from pickeval.metrics import (
    delong_test,
    failure_breakdown,
    roc_auc_score,
    scene_bootstrap_auc_difference,
    scene_resample_counts,
)
from pickeval.metrics.bootstrap import GroupedPicks
from pickeval.schemas.outcomes import Outcome

if TYPE_CHECKING:
    from numpy.typing import NDArray


@dataclass(frozen=True)
class Predictions:
    outcomes: NDArray[np.int64]
    success: NDArray[np.bool_]
    model: NDArray[np.float64]
    baseline: NDArray[np.float64]
    scenes: NDArray[np.int64]


def synthesise(n_picks: int, n_scenes: int, seed: int = 0) -> Predictions:
    rng = np.random.default_rng(seed)
    scenes = np.sort(rng.integers(0, n_scenes, n_picks))
    clutter = rng.normal(size=n_scenes)[scenes]  # shared by the picks of a scene
    risk = -1.2 + 0.8 * clutter + rng.normal(size=n_picks)
    failed = rng.random(n_picks) < 1.0 / (1.0 + np.exp(-risk))
    failure_codes = np.array([o.value for o in Outcome if o.is_failure])
    outcomes = np.where(failed, rng.choice(failure_codes, n_picks), Outcome.SUCCESS.value)
    mispick = outcomes == Outcome.MISPICK
    model = -0.9 * risk - 0.6 * mispick + rng.normal(0, 0.8, n_picks)
    baseline = -0.7 * risk + rng.normal(0, 1.0, n_picks)
    return Predictions(outcomes, outcomes == Outcome.SUCCESS, model, baseline, scenes)


def sql_auc_seconds(data: Predictions) -> float | None:
    """The model's AUC by the ``roc_auc`` SQL macro (pickeval/sql/macros.sql) on a DuckDB connection
    holding the predictions as a table; checked against the Python AUC to 1e-12."""
    import duckdb
    import pyarrow as pa

    from pickeval.sql.connect import _sql_text

    # The macro as the lake's connection defines it (the other macros need the lake's views).
    statements = _sql_text("macros.sql").split(";\n")
    (macro,) = [s for s in statements if "CREATE OR REPLACE MACRO roc_auc(" in s]
    con = duckdb.connect(":memory:")
    con.execute(macro)
    con.register("bench_predictions", pa.table({"label": data.success, "score": data.model}))
    start = time.perf_counter()
    ((auc, *_),) = con.sql("FROM roc_auc('bench_predictions', 'label', 'score')").fetchall()
    seconds = time.perf_counter() - start
    expected = roc_auc_score(data.success, data.model)
    if abs(auc - expected) > 1e-12:
        msg = f"SQL AUC {auc!r} differs from the Python AUC {expected!r}"
        raise AssertionError(msg)
    return seconds


def sklearn_bootstrap_seconds(data: Predictions, n_replicates: int, seed: int) -> float:
    """The same paired scene bootstrap as a Python loop over sklearn's roc_auc_score."""
    codes, n_groups = np.unique(data.scenes, return_inverse=True)[1], int(np.unique(data.scenes).size)
    picks = GroupedPicks(codes.astype(np.intp), n_groups)
    counts = scene_resample_counts(n_groups, n_replicates=n_replicates, seed=seed)
    start = time.perf_counter()
    for row in counts:
        idx = picks.picks_of(row)
        y = data.success[idx]
        sklearn_roc_auc_score(y, data.model[idx]) - sklearn_roc_auc_score(y, data.baseline[idx])
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--picks", type=int, default=1_000_000)
    parser.add_argument("--scenes", type=int, default=100_000)
    parser.add_argument("--replicates", type=int, default=1000)
    parser.add_argument("--sklearn-replicates", type=int, default=20)
    parser.add_argument("--threads", type=int, default=None, help="bootstrap threads (default: up to 4)")
    args = parser.parse_args()

    data = synthesise(args.picks, args.scenes)
    print(
        f"{args.picks:,} picks, {args.scenes:,} scenes, success rate {data.success.mean():.3f}, "
        f"{os.cpu_count()} CPUs visible"
    )
    rows: list[tuple[str, float]] = []
    cpu: list[float] = []

    def timed(label: str, step: object) -> object:
        start, start_cpu = time.perf_counter(), time.process_time()
        result = step()  # type: ignore[operator]
        rows.append((label, time.perf_counter() - start))
        cpu.append(time.process_time() - start_cpu)
        return result

    aucs = timed(
        "AUC of model and baseline",
        lambda: (roc_auc_score(data.success, data.model), roc_auc_score(data.success, data.baseline)),
    )
    test = timed("DeLong paired test", lambda: delong_test(data.success, data.model, data.baseline))
    interval = timed(
        f"scene bootstrap of the AUC difference, {args.replicates} replicates",
        lambda: scene_bootstrap_auc_difference(
            data.success,
            data.model,
            data.baseline,
            groups=data.scenes,
            n_replicates=args.replicates,
            seed=1,
            n_threads=args.threads,
        ),
    )
    breakdown = timed(
        f"failure breakdown, 20-point grid, {args.replicates} replicates",
        lambda: failure_breakdown(
            data.outcomes, data.model, data.baseline, groups=data.scenes, n_replicates=args.replicates, seed=1
        ),
    )
    ours_total = sum(seconds for _, seconds in rows)
    ours_bootstrap = rows[2][1]
    sklearn_seconds = sklearn_bootstrap_seconds(data, args.sklearn_replicates, seed=1)
    sklearn_extrapolated = sklearn_seconds * args.replicates / args.sklearn_replicates
    sql_seconds = sql_auc_seconds(data)

    print(f"\nAUC model {aucs[0]:.4f}, baseline {aucs[1]:.4f}")  # type: ignore[index]
    print(f"DeLong: difference {test.difference:+.4f}, z {test.z:.1f}, p {test.p_value:.2g}")  # type: ignore[attr-defined]
    print(f"bootstrap 95% interval of the difference: {interval.low:+.4f} .. {interval.high:+.4f}")  # type: ignore[attr-defined]
    mispick = breakdown.codes.index("mispick")  # type: ignore[attr-defined]
    k = int(np.argmin(np.abs(breakdown.acceptance - 0.8)))  # type: ignore[attr-defined]
    change = breakdown.relative_change  # type: ignore[attr-defined]
    print(
        f"mispick at {breakdown.acceptance[k]:.0%} acceptance: {change.estimate[k, mispick]:+.1%} "  # type: ignore[attr-defined]
        f"({change.low[k, mispick]:+.1%} .. {change.high[k, mispick]:+.1%})"
    )

    # CPU seconds (all threads of this process) beside wall seconds: on a shared machine the wall
    # time also counts waiting for other processes.
    print(f"\n{'step':<62} {'seconds':>9} {'cpu s':>9}")
    for (label, seconds), cpu_seconds in zip(rows, cpu, strict=True):
        print(f"{label:<62} {seconds:9.2f} {cpu_seconds:9.2f}")
    print(f"{'evaluation total (steps above)':<62} {ours_total:9.2f} {sum(cpu):9.2f}")
    measured = f"sklearn roc_auc_score loop, {args.sklearn_replicates} replicates (measured)"
    print(f"{measured:<62} {sklearn_seconds:9.2f}")
    print(f"{f'sklearn loop extrapolated to {args.replicates} replicates':<62} {sklearn_extrapolated:9.2f}")
    print(f"{'SQL AUC':<62} {'n/a' if sql_seconds is None else f'{sql_seconds:9.2f}':>9}")
    print(f"\nbootstrap speed-up over the sklearn loop: {sklearn_extrapolated / ours_bootstrap:.0f}x")


if __name__ == "__main__":
    main()
