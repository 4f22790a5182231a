"""`bench/off_policy_study.py` end to end at a tiny size: the table's shape, and each number read back
from the lakes the study wrote (its stored `policy_evaluations` rows, the closed loop's picks)."""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.evaluate.policy_rows import read_policy_run, rows_of
from pickeval.lake import Lake
from tests.bench._scripts import load_script

if TYPE_CHECKING:
    from types import ModuleType

    from pickeval.evaluate.policy_rows import PolicyRow

SIZES = (30, 40)
Study = tuple["ModuleType", Path, list[str]]
SEEDS = 2


def _bench() -> ModuleType:
    return load_script("off_policy_study")


# The study drives every command of the off-policy path on several simulated lakes: 12 minutes at its
# tiny size on two shared cores, most of CI's budget, so it runs on request as the sized demo test does.
pytestmark = pytest.mark.skipif(
    not os.environ.get("PICKEVAL_LONG_TESTS"),
    reason="runs the off-policy study end to end (about 12 minutes); runs with PICKEVAL_LONG_TESTS=1",
)


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> Study:
    bench = _bench()
    root = tmp_path_factory.mktemp("study")
    out = root / "study.md"
    args = ["--sizes", ",".join(map(str, SIZES)), "--seeds", str(SEEDS), "--coverage-size", "30"]
    args += ["--train-size", "60", "--replicates", "20", "--work", str(root / "w"), "--out", str(out)]
    assert bench.main(args) == 0
    return bench, root / "w", out.read_text().splitlines()


def _rows(lines: list[str], heading: str) -> list[list[str]]:
    """The body rows of the first table after ``heading``, split into cells."""
    start = next(i for i, line in enumerate(lines) if line.startswith(heading))
    table: list[list[str]] = []
    for line in lines[start + 1 :]:
        if table and not line.startswith("|"):
            break
        if line.startswith("|"):
            table.append([c.strip() for c in line.strip("|").split("|")])
    return table[2:]


def _table(study: Study, heading: str) -> tuple[ModuleType, Path, list[list[str]]]:
    """The study's script, its working folder and the body of its table under ``heading``."""
    bench, work, lines = study
    return bench, work, _rows(lines, heading)


def _stored(work: Path, name: str) -> list[PolicyRow]:
    """The stored rows of the policy run of the study's lake ``name``."""
    return rows_of(read_policy_run(Lake(work / name / "lake")))


@pytest.mark.slow
def test_the_study_table_has_a_row_per_log_target_and_rate_read_from_the_stored_rows(
    study: Study,
) -> None:
    bench, work, body = _table(study, "### Estimates")
    assert {len(r) for r in body} == {4 + len(bench.ESTIMATORS) + 4}
    assert len(body) == len(SIZES) * len(bench.POLICIES) * 2 * len(bench.RATES)
    for (k, (policy, _)), scenes in itertools.product(enumerate(bench.POLICIES), SIZES):
        stored = _stored(work, f"log-{k}-{scenes}")
        for row in body:
            if row[:2] != [policy, str(scenes)]:
                continue
            target, rate = row[2], row[3]
            own = {r.estimator: r for r in stored if bench.target_of(r) == target and r.rate == rate}
            assert row[4 : 4 + len(bench.ESTIMATORS)] == [bench.cell(own[e]) for e in bench.ESTIMATORS]
            truth = own["snips"].truth
            assert truth is not None and row[4 + len(bench.ESTIMATORS)] == f"{truth:.4f}"
            picks = Lake(work / f"loop-{target}-{scenes}" / "lake").table("picks", columns=["outcome_code"])
            observed = np.mean(np.array(picks["outcome_code"].to_pylist(), dtype=object) == rate)
            assert row[5 + len(bench.ESTIMATORS)].startswith(f"{observed:.4f} [")


@pytest.mark.slow
def test_each_estimate_reads_the_whole_log_as_the_test_role_of_the_model_s_split(study: Study) -> None:
    # The log is a run of its own seed: the model learned from none of its picks (policy-eval would
    # refuse it otherwise; the study never allows an overlap), so every logged scene is read.
    bench, work, _ = study
    for (k, _policy), scenes in itertools.product(enumerate(bench.POLICIES), SIZES):
        lake = Lake(work / f"log-{k}-{scenes}" / "lake")
        stored = read_policy_run(lake)
        assert set(stored["split"].to_pylist()) == {bench.TRAIN_SPLIT}
        assert set(stored["split_role"].to_pylist()) == {"test"}
        logged = set(lake.table("picks", columns=["scene_id"]).column("scene_id").to_pylist())
        logging = [r for r in stored.to_pylist() if r["role"] == "logging"]
        assert logging and {r["n_scenes"] for r in logging} == {len(logged)}


@pytest.mark.slow
def test_the_coverage_table_counts_the_stored_intervals_that_hold_the_truth(
    study: Study,
) -> None:
    bench, work, body = _table(study, "### Coverage")
    assert len(body) == len(bench.POLICIES) * 2 * len(bench.RATES)
    for k, (policy, _) in enumerate(bench.POLICIES):
        stored = [_stored(work, f"cov-{k}-{s}") for s in range(SEEDS)]
        for row in body:
            if row[0] != policy:
                continue
            for estimator, shown in zip(bench.ESTIMATORS, row[3:], strict=True):
                held = [
                    r.low <= r.truth <= r.high
                    for rows in stored
                    for r in rows
                    if bench.target_of(r) == row[1] and r.rate == row[2] and r.estimator == estimator
                    if r.truth is not None and np.isfinite([r.low, r.high]).all()
                ]
                assert shown == (f"{sum(held) / len(held):.2f} ({sum(held)}/{len(held)})" if held else "n/e")
    stages = _rows(study[2], "### Run time")
    assert [s[0] for s in stages][-1] == "total" and all(float(s[1]) >= 0 for s in stages)
