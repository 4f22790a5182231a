"""`bench/off_policy_study.py`'s options, without running the study: which logging policies it runs."""

from __future__ import annotations

import pytest

from tests.bench.test_off_policy_study import _bench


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
