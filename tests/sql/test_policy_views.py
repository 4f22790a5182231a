"""The policy-eval views: the newest run's estimates as a person reads them, empty on a young lake."""

from __future__ import annotations

import shlex
from typing import TYPE_CHECKING

from typer.testing import CliRunner

from pickeval import sql
from pickeval.cli import app
from pickeval.evaluate.policy_eval import PolicyEvalOptions, evaluate_policies
from tests.evaluate._bandit_lake import write_bandit_lake
from tests.support.examples import examples

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


def test_policy_views_are_empty_before_any_run(tmp_path: Path) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=30, epsilon=1.0)
    con = sql.connect_sql(log.root)
    assert con.execute("SELECT count(*) FROM policy_estimates").fetchone() == (0,)
    assert con.execute("SELECT count(*) FROM policy_vs_logging").fetchone() == (0,)


def test_policy_estimates_show_the_newest_run_and_never_a_number_the_log_cannot_support(
    tmp_path: Path,
) -> None:
    log = write_bandit_lake(tmp_path / "lake", scenes=300, epsilon=1.0)
    evaluate_policies(log.root, [], options=PolicyEvalOptions(n_replicates=50, seed=1))
    newest = evaluate_policies(log.root, [], options=PolicyEvalOptions(n_replicates=50, seed=2))
    con = sql.connect_sql(log.root)
    assert con.execute("SELECT run_id, n_targets, logging_policies FROM latest_policy_run").fetchall() == [
        (newest.run_id, 1, "uniform")
    ]
    rows = con.execute("SELECT role, rate, estimator, status, shown, reason FROM policy_estimates").fetchall()
    assert len(rows) == len(newest.rows)
    for role, rate, estimator, status, shown, reason in rows:
        stored = newest.row("picker" if role == "target" else "logging", rate, estimator)
        if status == "ok":
            assert shown == f"{stored.estimate:.4f} [{stored.low:.4f}, {stored.high:.4f}]"
        else:
            assert shown in ("too few to tell", "not estimated") and reason == stored.reason
    side = con.execute(
        "SELECT model_name, rate, estimate, logged FROM policy_vs_logging WHERE estimator = 'ips'"
    ).fetchall()
    assert {r[1] for r in side} == {
        "success",
        "no_pick",
        "drop_in_tote",
        "amnesty",
        "multipick",
        "mispick",
        "damage",
    }
    assert all(r[0] == "picker" for r in side)


def test_the_off_policy_page_examples_return_rows_on_an_exploration_log(tmp_path: Path) -> None:
    """docs/off-policy.md's lines, on a lake of its own: policy-eval runs, each query returns rows."""
    log = write_bandit_lake(tmp_path / "lake", scenes=200, epsilon=1.0)
    block = next(e for e in examples("docs/off-policy.md") if e.role == "run")
    lines = [shlex.split(line.replace("lake/", str(log.root))) for line in block.commands()]
    assert [line[1] for line in lines] == ["policy-eval", "sql", "sql", "exploration-size"]
    for argv in lines:
        extra = ["--format", "csv"] if argv[1] == "sql" else []
        result = runner.invoke(app, [*argv[1:], *extra])
        assert result.exit_code == 0, (argv, result.output)
        if argv[1] == "sql":
            assert len(result.output.strip().splitlines()) > 1, (argv, result.output)  # a header and rows
