"""Issue 22's study: off-policy estimates from exploration logs beside the one-step truth and the closed loop.

    python bench/off_policy_study.py [--sizes 5000,20000] [--seeds 20] [--coverage-size 1000]
        [--train-size 5000] [--replicates 1000] [--policies NAMES] [--work DIR] [--out study.md]

``--sizes ""`` runs the coverage alone; ``--policies "epsilon-greedy 0.3"`` keeps some logging
policies (comma-separated names of ``POLICIES``).

Every step is a `pickeval` command a user can run (listed in the table's settings), run in this
process so that each costs no interpreter start:

1. the target model: a `standard` lake of ``item-cell`` (seed ``TRAIN_SEED``), its features, a
   scene split and ``pickeval train shallow``;
2. per logging policy (uniform, epsilon-greedy 0.1 and 0.3) and size: ``pickeval simulate --policy
   ... --candidate-truth --seed LOG_SEED``, ingest, ``features --candidates``, a split of the model's
   split name whose test role is the whole log (``split --shares 0,0,1``), ``predict
   --candidates`` of the shallow model, ``policy-eval`` with the shallow model as the reward model
   (so the picker gets DM and DR too);
3. per target and size, the closed loop: ``simulate --policy model:picker`` / ``model:CKPT`` on the
   same seed, ingested, its observed rates with a tote-bootstrap interval;
4. coverage: steps 2 at ``--coverage-size`` for ``--seeds`` seeds; per estimator the share of 95 %
   intervals that hold the one-step truth, with its binomial error at the nominal rate.

Every number of the table is read back from the lake's stored ``policy_evaluations`` rows (the
closed loop from its ``picks``). Settings are the constants below and the command line: nothing is
chosen after a result is seen.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from typer.main import get_command

from pickeval.cli import app
from pickeval.evaluate.policy_rows import read_policy_run, rows_of
from pickeval.lake import Lake
from pickeval.metrics.bootstrap import scene_bootstrap

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.evaluate.policy_rows import PolicyRow

CELL = "item-cell.toml"
TRAIN_SEED = 9_001
LOG_SEED = 22
COVERAGE_SEED = 2_200
BOOTSTRAP_SEED = 0
CONFIDENCE = 0.95
TRAIN_SPLIT = "default"
POLICIES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("uniform", ("--policy", "uniform")),
    ("epsilon-greedy 0.1", ("--policy", "epsilon-greedy", "--epsilon", "0.1")),
    ("epsilon-greedy 0.3", ("--policy", "epsilon-greedy", "--epsilon", "0.3")),
)
ESTIMATORS = ("ips", "snips", "dm", "dr", "switch_dr")
RATES = ("success", "multipick", "mispick")
PICKER = "picker"
SHALLOW = "shallow"


@dataclass
class Study:
    """The study's working folder, its timings and the commands it ran."""

    work: Path
    replicates: int
    stages: dict[str, float] = field(default_factory=dict)
    commands: list[str] = field(default_factory=list)

    def cli(self, *args: str) -> None:
        """Run ``pickeval ARGS`` as a user would; a nonzero exit stops the study."""
        self.commands.append("pickeval " + " ".join(args))
        code = get_command(app).main(args=list(args), prog_name="pickeval", standalone_mode=False)
        if code not in (None, 0):
            sys.exit(f"pickeval {' '.join(args)}: exit {code}")

    def timed(self, stage: str, started: float) -> None:
        self.stages[stage] = self.stages.get(stage, 0.0) + time.perf_counter() - started

    def lake_of(self, name: str, scenes: int, seed: int, policy: Sequence[str], *, truth: bool) -> Path:
        """Simulate ``scenes`` of the cell under ``policy`` and ingest them into a new lake."""
        logs, lake = self.work / name / "logs", self.work / name / "lake"
        extra = ["--candidate-truth"] if truth else []
        self.cli("simulate", "--config", CELL, "--scenes", str(scenes), "--out", str(logs),
                 "--seed", str(seed), *policy, *extra)  # fmt: skip
        self.cli("ingest", str(logs), "--lake", str(lake), "--workers", "1")
        return lake

    def train_target(self, scenes: int) -> Path:
        """The shallow model, trained on a `standard` lake of its own seed."""
        started = time.perf_counter()
        lake = self.lake_of("train", scenes, TRAIN_SEED, ("--policy", "standard"), truth=False)
        self.cli("features", "--lake", str(lake), "--no-crops")
        self.cli("split", "--lake", str(lake), "--name", TRAIN_SPLIT)
        checkpoint = self.work / "train" / "shallow"
        self.cli("train", "shallow", "--lake", str(lake), "--split", TRAIN_SPLIT, "--out", str(checkpoint))
        self.timed("train the shallow target", started)
        return checkpoint

    def estimate(
        self, name: str, scenes: int, seed: int, policy: Sequence[str], model: Path
    ) -> list[PolicyRow]:
        """Log ``scenes`` under ``policy`` and estimate both targets; the stored rows of the run."""
        started = time.perf_counter()
        lake = self.lake_of(name, scenes, seed, policy, truth=True)
        self.cli("features", "--lake", str(lake), "--no-crops", "--candidates")
        # policy-eval reads the test role of the split the model was trained on: the log is a run of
        # its own seed, none of whose picks the model learned from, so all of it is that role.
        self.cli("split", "--lake", str(lake), "--name", TRAIN_SPLIT, "--shares", "0,0,1")
        self.cli("predict", "--lake", str(lake), "--model", str(model), "--candidates")
        self.timed("exploration logs", started)
        started = time.perf_counter()
        self.cli("policy-eval", "--lake", str(lake), "--models", str(model), "--reward-model", str(model),
                 "--estimators", ",".join(ESTIMATORS), "--replicates", str(self.replicates),
                 "--seed", str(BOOTSTRAP_SEED), "--confidence", str(CONFIDENCE))  # fmt: skip
        self.timed("policy-eval", started)
        return rows_of(read_policy_run(Lake(lake)))

    def closed_loop(
        self, name: str, scenes: int, seed: int, policy: str
    ) -> dict[str, tuple[float, float, float]]:
        """The target run as the picker on ``seed``: each rate observed, with its tote-bootstrap interval."""
        started = time.perf_counter()
        lake = self.lake_of(name, scenes, seed, ("--policy", policy), truth=False)
        picks = Lake(lake).table("picks", columns=["scene_id", "attempt_id", "outcome_code", "tote_id"])
        picks = picks.sort_by([("scene_id", "ascending"), ("attempt_id", "ascending")])
        outcome = np.array(picks["outcome_code"].to_pylist(), dtype=object)
        groups = np.array([str(t) for t in picks["tote_id"].to_pylist()], dtype=object)
        observed = {}
        for rate in RATES:
            reward = np.asarray(outcome == rate, dtype=np.float64)
            interval = scene_bootstrap(_mean, reward, reward, groups=groups, n_replicates=self.replicates,
                                       seed=BOOTSTRAP_SEED, confidence=CONFIDENCE)  # fmt: skip
            observed[rate] = (interval.estimate, interval.low, interval.high)
        self.timed("closed loop", started)
        return observed


def _mean(values: NDArray[np.generic], _unused: NDArray[np.generic]) -> float:
    return float(np.asarray(values, dtype=np.float64).mean())


def target_of(row: PolicyRow) -> str | None:
    """The study's name of the row's target (None: the logging policy's own rows)."""
    if row.role != "target":
        return None
    return PICKER if row.model_kind == PICKER else SHALLOW


def cell(row: PolicyRow) -> str:
    """One estimate as the table shows it: the number and interval, marked where it cannot tell."""
    if row.status == "not_estimated" or not all(math.isfinite(v) for v in (row.estimate, row.low, row.high)):
        return "n/e"
    mark = " (too few)" if row.status == "too_few" else ""
    return f"{row.estimate:.4f} [{row.low:.4f}, {row.high:.4f}]{mark}"


def interval_text(values: tuple[float, float, float]) -> str:
    return f"{values[0]:.4f} [{values[1]:.4f}, {values[2]:.4f}]"


def estimate_table(
    runs: dict[tuple[str, int], list[PolicyRow]],
    loops: dict[tuple[str, int], dict[str, tuple[float, float, float]]],
) -> list[str]:
    head = ["log", "scenes", "target", "rate", *ESTIMATORS, "one-step truth", "closed loop", "ESS", "matches"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (policy, scenes), rows in runs.items():
        for target in (PICKER, SHALLOW):
            for rate in RATES:
                own = {r.estimator: r for r in rows if target_of(r) == target and r.rate == rate}
                first = own[ESTIMATORS[0]]
                truth = "n/a" if first.truth is None else f"{first.truth:.4f}"
                loop = interval_text(loops[(target, scenes)][rate])
                cells = [cell(own[e]) for e in ESTIMATORS]
                ess = f"{first.effective_sample_size:.1f}"
                lines.append(
                    f"| {policy} | {scenes} | {target} | {rate} | "
                    + " | ".join([*cells, truth, loop, ess, str(first.matches)])
                    + " |"
                )
    return lines


def coverage_table(coverage: dict[str, list[list[PolicyRow]]], *, stated_only: bool = False) -> list[str]:
    """Per log, target, rate and estimator: how many seeds' intervals hold the one-step truth.

    ``stated_only``: only the rows policy-eval states (status ``ok``), the rates a report shows; the
    others it reads as too few to tell, and their intervals are not claims."""
    head = ["log", "target", "rate", *ESTIMATORS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for policy, seeds in coverage.items():
        for target in (PICKER, SHALLOW):
            for rate in RATES:
                cells = []
                for estimator in ESTIMATORS:
                    held, n = 0, 0
                    for rows in seeds:
                        (row,) = [
                            r
                            for r in rows
                            if target_of(r) == target and r.rate == rate and r.estimator == estimator
                        ]
                        if row.truth is None or not (math.isfinite(row.low) and math.isfinite(row.high)):
                            continue
                        if stated_only and row.status != "ok":
                            continue
                        n += 1
                        held += int(row.low <= row.truth <= row.high)
                    cells.append(f"{held / n:.2f} ({held}/{n})" if n else "n/e")
                lines.append(f"| {policy} | {target} | {rate} | " + " | ".join(cells) + " |")
    return lines


def reread_coverage(
    work: Path, policies: Sequence[tuple[str, tuple[str, ...]]]
) -> dict[str, list[list[PolicyRow]]]:
    """The coverage logs' stored rows of an earlier run's ``work`` folder (``cov-K-S``), per policy."""
    coverage: dict[str, list[list[PolicyRow]]] = {}
    for k, (policy, _) in enumerate(policies):
        seeds = sorted(work.glob(f"cov-{k}-*"), key=lambda p: int(p.name.rsplit("-", 1)[1]))
        coverage[policy] = [rows_of(read_policy_run(Lake(folder / "lake"))) for folder in seeds]
    return coverage


def coverage_section(
    coverage: dict[str, list[list[PolicyRow]]], *, seeds: int, coverage_size: int
) -> list[str]:
    nominal_error = math.sqrt(CONFIDENCE * (1 - CONFIDENCE) / max(seeds, 1))
    return [
        f"### Coverage of the {CONFIDENCE:.0%} intervals of the one-step truth",
        "",
        f"{seeds} seeds ({COVERAGE_SEED} ..) of {coverage_size} scenes per log; share of seeds whose "
        f"interval holds the truth (held/seeds with an interval); binomial error at the nominal rate: "
        f"+/- {nominal_error:.3f} (one standard error over {seeds} seeds).",
        "",
        *coverage_table(coverage),
        "",
        "Of the rows policy-eval states (the others read too few to tell):",
        "",
        *coverage_table(coverage, stated_only=True),
    ]


def chosen_policies(names: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The logging policies of ``POLICIES`` named in ``names`` (comma-separated; empty: all), in its order."""
    wanted = [n.strip() for n in names.split(",") if n.strip()]
    known = [name for name, _ in POLICIES]
    unknown = [n for n in wanted if n not in known]
    if unknown:
        msg = f"--policies: no logging policy {', '.join(map(repr, unknown))}; known: {', '.join(known)}"
        raise ValueError(msg)
    return tuple(p for p in POLICIES if not wanted or p[0] in wanted)


def run_study(
    *,
    sizes: Sequence[int],
    seeds: int,
    coverage_size: int,
    train_size: int,
    replicates: int,
    work: Path,
    policies: Sequence[tuple[str, tuple[str, ...]]] = POLICIES,
) -> list[str]:
    """Run every stage and return the Markdown of the study."""
    study = Study(work, replicates)
    begun = time.perf_counter()
    model = study.train_target(train_size)
    runs: dict[tuple[str, int], list[PolicyRow]] = {}
    loops: dict[tuple[str, int], dict[str, tuple[float, float, float]]] = {}
    for scenes in sizes:
        for k, (policy, options) in enumerate(policies):
            runs[(policy, scenes)] = study.estimate(f"log-{k}-{scenes}", scenes, LOG_SEED, options, model)
        loops[(PICKER, scenes)] = study.closed_loop(f"loop-picker-{scenes}", scenes, LOG_SEED, "model:picker")
        loops[(SHALLOW, scenes)] = study.closed_loop(
            f"loop-shallow-{scenes}", scenes, LOG_SEED, f"model:{model}"
        )
    coverage: dict[str, list[list[PolicyRow]]] = {policy: [] for policy, _ in policies}
    started = time.perf_counter()
    for s in range(seeds):
        for k, (policy, options) in enumerate(policies):
            rows = study.estimate(f"cov-{k}-{s}", coverage_size, COVERAGE_SEED + s, options, model)
            coverage[policy].append(rows)
    study.stages["of which coverage (its logs and policy-eval)"] = time.perf_counter() - started
    total = time.perf_counter() - begun
    out = [
        "### Estimates beside the one-step truth and the closed loop",
        "",
        f"`{CELL}`; each cell: estimate [{CONFIDENCE:.0%} tote-bootstrap interval of {replicates} "
        "replicates]; n/e: not estimated; (too few): too few to tell by policy-eval's rules; closed loop: "
        f"the target as the picker on the log's seed ({LOG_SEED}), observed rate [tote-bootstrap "
        "interval]; ESS and matches of the target's choices in the log.",
        "",
        *estimate_table(runs, loops),
        "",
        *coverage_section(coverage, seeds=seeds, coverage_size=coverage_size),
        "",
        "### Run time and settings",
        "",
        "| stage | seconds |",
        "|---|---|",
        *[f"| {stage} | {seconds:.0f} |" for stage, seconds in study.stages.items()],
        f"| total | {total:.0f} |",
        "",
        f"Sizes {', '.join(map(str, sizes))}; training lake {train_size} `standard` scenes "
        f"(seed {TRAIN_SEED}); log seed {LOG_SEED}; bootstrap seed {BOOTSTRAP_SEED}; policies: "
        + ", ".join(" ".join(options) for _, options in policies)
        + f"; {len(study.commands)} commands, the first of each kind:",
        "",
        *[f"    {c}" for c in {_kind(c): c for c in reversed(study.commands)}.values()],
    ]
    return out


def _kind(command: str) -> str:
    """A command's kind: its subcommand, and the policy it simulates."""
    words = command.split()
    policy = words[words.index("--policy") + 1] if "--policy" in words else ""
    sub = words[1:3] if words[1] == "train" else words[1:2]
    return " ".join([*sub, policy.split(":")[0]])


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--sizes", default="5000,20000", help="Scenes of each exploration log, comma-separated."
    )
    parser.add_argument("--seeds", type=int, default=20, help="Seeds of the coverage logs.")
    parser.add_argument("--coverage-size", type=int, default=1000, help="Scenes of each coverage log.")
    parser.add_argument("--train-size", type=int, default=5000, help="Scenes of the target's training lake.")
    parser.add_argument("--replicates", type=int, default=1000, help="Tote-bootstrap replicates.")
    parser.add_argument(
        "--work", type=Path, default=Path("off-policy-study"), help="New folder for the lakes."
    )
    parser.add_argument("--out", type=Path, default=None, help="Write the Markdown table here too.")
    parser.add_argument(
        "--policies", default="", help="Logging policies to run, comma-separated names (default: all)."
    )
    parser.add_argument(
        "--reread",
        action="store_true",
        help="Run nothing: print the coverage tables of an earlier run's --work from its stored rows.",
    )
    args = parser.parse_args(argv)
    try:
        policies = chosen_policies(args.policies)
    except ValueError as err:
        parser.error(str(err))
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    if args.reread:
        coverage = reread_coverage(args.work, policies)
        found = {len(seeds) for seeds in coverage.values()}
        if found != {args.seeds}:
            parser.error(
                f"--work {args.work}: {sorted(found)} coverage logs a policy, not --seeds {args.seeds}"
            )
        text = "\n".join(coverage_section(coverage, seeds=args.seeds, coverage_size=args.coverage_size))
    elif args.work.exists() and any(args.work.iterdir()):
        parser.error(f"--work {args.work}: not empty; name a new folder (the study makes its own lakes)")
    else:
        text = "\n".join(
            run_study(
                sizes=sizes,
                seeds=args.seeds,
                coverage_size=args.coverage_size,
                train_size=args.train_size,
                replicates=args.replicates,
                work=args.work,
                policies=policies,
            )
        )
    print(text)
    if args.out is not None:
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
