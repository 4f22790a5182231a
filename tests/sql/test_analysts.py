"""SQL for analysts: the AUC macros equal the Python AUC to 1e-12 (ties included), the acceptance
and breakdown macros equal pickeval.metrics (the guide's own blocks: tests/sql/test_guide.py)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pytest

from pickeval.metrics import failure_breakdown, roc_auc_score, threshold_at_acceptance
from pickeval.sql import connect_sql

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate.run import EvaluationRun


def _scores(n: int, *, seed: int, ties: int | None) -> pa.Table:
    rng = np.random.default_rng(seed)
    score = rng.normal(size=n)
    if ties is not None:
        score = np.round(score * ties) / ties  # few distinct values: many ties across classes
    label = rng.random(n) < 1 / (1 + np.exp(-1.3 * score))
    group = rng.integers(0, 4, n).astype(str)
    return pa.table({"y": label, "s": score, "g": group})


@pytest.mark.parametrize(("n", "ties"), [(50, None), (5000, None), (5000, 2), (20_000, 10), (7, 1)])
def test_sql_auc_equals_python_auc(sim_lake: Path, n: int, ties: int | None) -> None:
    con = connect_sql(sim_lake)
    data = _scores(n, seed=n + (ties or 0), ties=ties)
    con.register("scores", data)
    ((auc, count, n_success, n_failure),) = con.sql("FROM roc_auc('scores', 'y', 's')").fetchall()
    y, s = data["y"].to_numpy(zero_copy_only=False), data["s"].to_numpy()
    assert abs(auc - roc_auc_score(y, s)) <= 1e-12
    assert (count, n_success, n_failure) == (n, int(y.sum()), n - int(y.sum()))
    groups = dict((g, a) for g, a, *_ in con.sql("FROM auc_by('scores', 'y', 's', 'g')").fetchall())
    for g in np.unique(data["g"].to_numpy(zero_copy_only=False)):
        members = data["g"].to_numpy(zero_copy_only=False) == g
        if y[members].all() or not y[members].any():
            assert groups[g] is None
        else:
            assert abs(groups[g] - roc_auc_score(y[members], s[members])) <= 1e-12


def test_sql_auc_leaves_out_null_and_nan_scores(sim_lake: Path) -> None:
    con = connect_sql(sim_lake)
    con.register(
        "t", pa.table({"y": [True, False, True, None, False], "s": [0.9, 0.1, None, 0.5, float("nan")]})
    )
    assert con.sql("FROM roc_auc('t', 'y', 's')").fetchall() == [(1.0, 2, 1, 1)]


def _test_picks(con: object, model: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    rows = con.sql(  # type: ignore[attr-defined]
        "SELECT p.pick_id, p.label, p.outcome, p.score, p.scene_id FROM pick_predictions AS p "
        "JOIN splits AS s USING (pick_id) WHERE s.split = 'default' AND s.role = 'test' AND p.model_id = ? "
        "ORDER BY p.pick_id",
        params=[model],
    ).fetchall()
    _, label, outcome, score, scene = zip(*rows, strict=True)
    return np.array(label), np.array(outcome), np.array(score), list(scene)


def test_sql_auc_of_predictions_equals_the_stored_evaluation(
    evaluated_lake: tuple[Path, EvaluationRun],
) -> None:
    lake, run = evaluated_lake
    con = connect_sql(lake)
    con.execute(
        "CREATE TEMP VIEW test_scores AS SELECT p.* FROM pick_predictions AS p "
        "JOIN splits AS s USING (pick_id) "
        "WHERE s.split = 'default' AND s.role = 'test'"
    )
    by_model = {
        m: a for m, a, *_ in con.sql("FROM auc_by('test_scores', 'label', 'score', 'model_id')").fetchall()
    }
    for model in run.models:
        assert (
            abs(by_model[model.model_id] - run.metric(model.model_id, "auc", method="delong").value) <= 1e-12
        )
    stored = con.sql(
        "SELECT model_id, value FROM evaluations "
        "WHERE metric = 'auc' AND method = 'delong' AND slice_column = ''"
    ).fetchall()
    assert {m: v for m, v in stored} == {
        m.model_id: run.metric(m.model_id, "auc", method="delong").value for m in run.models
    }


def test_acceptance_curve_and_breakdown_equal_pickeval_evaluate(
    evaluated_lake: tuple[Path, EvaluationRun],
) -> None:
    lake, run = evaluated_lake
    con = connect_sql(lake)
    model = next(m.model_id for m in run.models if m.kind == "shallow")
    y, outcome, score, scenes = _test_picks(con, model)
    _, _, base, _ = _test_picks(con, "picker")
    curve = con.sql(
        "SELECT acceptance, threshold, n_accepted, failure_rate, mispick_rate "
        "FROM acceptance_curve(?, split_name := 'default')",
        params=[model],
    ).fetchall()
    assert len(curve) == 20
    for acceptance, threshold, n_accepted, failure_rate, mispick_rate in curve:
        point = threshold_at_acceptance(y, score, acceptance)
        assert threshold == point.threshold and n_accepted == point.tp + point.fp
        assert abs(failure_rate - point.fp / (point.tp + point.fp)) <= 1e-12
        accepted = score >= threshold
        assert abs(mispick_rate - np.mean(outcome[accepted] == 5)) <= 1e-12
    python = failure_breakdown(outcome, score, base, groups=scenes, acceptance=[0.8], n_replicates=10, seed=0)
    sql = con.sql(
        "FROM failure_breakdown(?, 'picker', 0.8, split_name := 'default')", params=[model]
    ).fetchall()
    assert [r[0] for r in sql] == list(python.codes)
    for c, row in enumerate(sql):
        assert abs(row[3] - python.model_rate.estimate[0, c]) <= 1e-12
        assert abs(row[6] - python.baseline_rate.estimate[0, c]) <= 1e-12
        change = python.relative_change.estimate[0, c]
        assert (row[7] is None and np.isnan(change)) or abs(row[7] - change) <= 1e-12
