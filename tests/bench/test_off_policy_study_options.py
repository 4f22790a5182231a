"""`bench/off_policy_study.py`'s options, without running the study: which logging policies it runs."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.evaluate.policy_rows import PolicyRow
from tests.bench.test_off_policy_study import _bench

if TYPE_CHECKING:
    from pathlib import Path
    from types import ModuleType


def test_no_policies_named_runs_every_logging_policy() -> None:
    bench = _bench()
    assert bench.chosen_policies("") == bench.POLICIES


def test_named_policies_keep_the_table_s_order() -> None:
    bench = _bench()
    chosen = bench.chosen_policies("epsilon-greedy 0.3, uniform")
    assert [name for name, _ in chosen] == ["uniform", "epsilon-greedy 0.3"]
    assert chosen[1][1] == ("--policy", "epsilon-greedy", "--epsilon", "0.3")


def test_an_unknown_policy_is_refused_with_the_known_names(capsys: pytest.CaptureFixture[str]) -> None:
    bench = _bench()
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--policies", "softmax 2", "--work", "unused"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "--policies: no logging policy 'softmax 2'; known: uniform, epsilon-greedy 0.1" in err


def _row(bench: ModuleType, target: str, rate: str, estimator: str, *, interval: tuple[float, float],
         status: str) -> PolicyRow:  # fmt: skip
    kind = "picker" if target == bench.PICKER else "shallow"
    return PolicyRow(
        model_id=kind, model_name=kind, model_kind=kind, role="target", rate=rate, estimator=estimator,
        estimate=sum(interval) / 2, low=interval[0], high=interval[1], status=status, reason="",
        truth=0.9, effective_sample_size=50.0, matches=50, n_scenes=100, n_groups=10,
        accepted_share=None, reward_model_id=None,
    )  # fmt: skip


def _seed(bench: ModuleType, *, holds: bool, status: str) -> list[PolicyRow]:
    """One seed's rows: every target, rate and estimator with an interval that holds 0.9 or not."""
    interval = (0.85, 0.95) if holds else (0.6, 0.7)
    return [
        _row(bench, target, rate, estimator, interval=interval, status=status)
        for target in (bench.PICKER, bench.SHALLOW)
        for rate in bench.RATES
        for estimator in bench.ESTIMATORS
    ]


def test_the_stated_coverage_counts_only_the_rows_policy_eval_states() -> None:
    bench = _bench()
    # three seeds: a stated hit, a stated miss, an unstated miss
    seeds = [_seed(bench, holds=True, status="ok"), _seed(bench, holds=False, status="ok")]
    seeds.append(_seed(bench, holds=False, status="too_few"))
    every = bench.coverage_table({"uniform": seeds})
    stated = bench.coverage_table({"uniform": seeds}, stated_only=True)
    assert every[2].startswith("| uniform | picker | success | 0.33 (1/3) |")
    assert stated[2].startswith("| uniform | picker | success | 0.50 (1/2) |")
    only_unstated = bench.coverage_table({"uniform": seeds[2:]}, stated_only=True)
    assert only_unstated[2] == "| uniform | picker | success | " + " | ".join(["n/e"] * 5) + " |"


def test_reread_needs_the_run_s_seed_count(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bench = _bench()
    with pytest.raises(SystemExit) as exit_info:
        bench.main(["--reread", "--work", str(tmp_path), "--seeds", "3", "--policies", "uniform"])
    assert exit_info.value.code == 2
    assert "[0] coverage logs a policy, not --seeds 3" in capsys.readouterr().err
