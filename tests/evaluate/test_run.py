"""Evaluation runs: every metric of every model on the same picks, stored once, summarised."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ConfigError
from pickeval.evaluate.run import EvaluationOptions, evaluate_models, read_run
from pickeval.lake import Lake
from pickeval.schemas.results import EVALUATIONS

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate.rows import MetricRow
    from pickeval.evaluate.run import EvaluationRun


def _value(row: MetricRow) -> float:
    """The number of a metric row that must have one."""
    assert row.value is not None, row
    return row.value


def test_a_run_holds_every_metric_for_every_model(evaluated_lake: tuple[Path, EvaluationRun]) -> None:
    lake, run = evaluated_lake
    assert run.stored and run.split == "default" and run.role == "test"
    assert run.models[0].model_id == "picker" == run.baseline.model_id
    kinds = {m.kind for m in run.models}
    assert kinds == {"picker", "shallow", "oracle"}
    metrics = {(r.model_id, r.metric, r.method) for r in run.rows if r.slice_column == ""}
    for model in run.models:
        mid = model.model_id
        assert {
            (mid, "auc", "delong"),
            (mid, "auc", "scene_bootstrap"),
            (mid, "average_precision", "point"),
        } <= metrics
        for point in ("at_baseline_acceptance", "at_fpr", "youden"):
            for quantity in ("threshold", "tp", "fp", "tn", "fn", "failure_rate"):
                assert (mid, f"{point}.{quantity}", "operating_point") in metrics
        probability = model.score_kind == "probability"
        assert ((mid, "brier", "point") in metrics) is probability  # the picker's score is no probability
        if mid != "picker":
            assert (mid, "delong_p", "delong_paired") in metrics
            assert (mid, "auc_difference", "scene_bootstrap_paired") in metrics
    columns = {r.slice_column for r in run.rows}
    assert {"cell_id", "date", "semantic_class", "occlusion", "segment_size", "acceptance"} <= columns
    too_small = [r for r in run.rows if r.method == "too_small"]
    assert all(r.value is None and min(r.n_success, r.n_failure) < 10 for r in too_small)
    auc = run.metric("picker", "auc", method="delong")
    assert auc.low is not None and auc.high is not None and auc.value is not None
    assert auc.low <= auc.value <= auc.high
    assert auc.n == run.n == auc.n_success + auc.n_failure
    at = run.metric(run.models[1].model_id, "at_baseline_acceptance.acceptance")
    assert at.value is not None and at.value >= 0.8
    stored = read_run(lake, run.run_id)
    assert stored.num_rows == len(run.rows) and stored.schema.names == EVALUATIONS.names
    assert set(stored.column("cell_id").to_pylist()) == {"_all"}


def test_a_run_stores_the_curves_a_report_draws(evaluated_lake: tuple[Path, EvaluationRun]) -> None:
    _, run = evaluated_lake
    for model in run.models:
        mid = model.model_id
        roc = [r for r in run.rows if r.model_id == mid and r.metric == "roc.tpr"]
        pr = [r for r in run.rows if r.model_id == mid and r.metric == "pr.precision"]
        assert len(roc) == len(pr) == 41 and {r.slice_column for r in roc} == {"fpr"}
        assert all(r.low is not None and r.high is not None and r.value is not None for r in roc[1:])
        assert roc[-1].value == 1.0
        observed = [r for r in run.rows if r.model_id == mid and r.metric == "calibration.observed"]
        # reliability only for probabilities; its bins hold every evaluated pick
        assert bool(observed) is (model.score_kind == "probability")
        if observed:
            assert sum(r.n for r in observed) == run.n


def test_the_summary_names_auc_p_and_the_breakdown(evaluated_lake: tuple[Path, EvaluationRun]) -> None:
    _, run = evaluated_lake
    text = "\n".join(run.summary_lines())
    assert "p (DeLong)" in text and "oracle" in text and "shallow" in text
    assert "failures among accepted picks at 80% acceptance" in text and "mispick" in text
    assert run.to_json()["rows"]


def test_running_the_same_evaluation_again_writes_nothing(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
) -> None:
    lake, run = evaluated_lake
    files = sorted((lake / "evaluations").rglob("*.parquet"))
    predictions = sorted((lake / "predictions").rglob("*.parquet"))
    again = evaluate_models(lake, [shallow_checkpoint, "oracle"], options=EvaluationOptions(n_replicates=200))
    assert again.run_id == run.run_id and not again.stored
    assert sorted((lake / "evaluations").rglob("*.parquet")) == files
    assert sorted((lake / "predictions").rglob("*.parquet")) == predictions


def test_options_are_checked() -> None:
    with pytest.raises(ConfigError, match="not both"):
        EvaluationOptions(acceptance=0.5, baseline_threshold=0.3)
    with pytest.raises(ConfigError, match="acceptance"):
        EvaluationOptions(acceptance=1.5)


def test_built_ins_alone_evaluate_all_picks_and_unknown_slices_are_refused(sim_lake: Path) -> None:
    run = evaluate_models(
        sim_lake, ["oracle"], options=EvaluationOptions(n_replicates=50, slices=()), store=False
    )
    assert run.role == "all" and run.n == Lake(sim_lake).table("picks", columns=["pick_id"]).num_rows
    with pytest.raises(ConfigError, match="not a built-in slice"):
        evaluate_models(
            sim_lake, ["oracle"], options=EvaluationOptions(slices=("no_such_column",)), store=False
        )


@pytest.mark.slow
@pytest.mark.skipif(
    not os.environ.get("PICKEVAL_LONG_TESTS"),
    reason="simulates 2 x 2,500 scenes (6 to 30 minutes on two cores); runs with PICKEVAL_LONG_TESTS=1",
)
def test_at_the_size_the_power_computation_gives_the_shallow_model_out_ranks_the_picker(
    tmp_path: Path,
) -> None:
    """The shallow model beats the picker with DeLong p < 0.01 on a fleet sized by pickeval's own power
    function (`pickeval.demo.FULL`: the fewest scenes whose expected test failures give DeLong at
    p < 0.01 a power of 95 % or more for the audit's expected difference), the cells' seeds as
    configured, a tote split 30 / 10 / 60.

    A fast size was tried first, fixed before looking: 2 x 300 scenes on the same split gave 285 test
    picks with 17 failures, shallow 0.804 against the picker's 0.689, p 0.08: not decided, as 17
    failures cannot decide such a difference (the power function asks for about 270). At this size one
    run gave 2,860 test picks with 276 failures, shallow 0.775 against 0.689, p 3.8e-08, the oracle
    0.945, mispicks -78 % at 80 % acceptance (29 minutes to build on two busy cores, seconds to train
    and evaluate). Nothing of the cell, the split or a seed was changed after either run.

    Not in CI: its build alone would take CI past its time budget on two cores, and no smaller fleet
    can decide (the power function says so). `make demo` runs the same size and says its verdict."""
    from pickeval.demo.plan import AUDIT, FULL
    from pickeval.metrics.power import paired_cases
    from pickeval.models import train_shallow
    from pickeval.splits import make_split
    from tests.support.model_lake import build_lake

    planned = FULL.power()
    assert planned.power is not None and planned.power >= 0.95 and planned.difference is not None
    needed = paired_cases(planned.difference, AUDIT.variance(), sig_level=0.01, power=0.95)
    assert planned.test_failures >= needed > 17  # the fast try's failures were far too few
    lake = build_lake(tmp_path, scenes=FULL.scenes)
    make_split(lake, name="sized", rule=FULL.rule)
    train_shallow(lake, split="sized", out=tmp_path / "shallow")
    run = evaluate_models(
        lake, [tmp_path / "shallow", "oracle"], split="sized", options=EvaluationOptions(n_replicates=200)
    )
    shallow = next(m.model_id for m in run.models if m.kind == "shallow")
    aucs = {mid: _value(run.metric(mid, "auc", method="delong")) for mid in ("picker", shallow, "oracle")}
    assert aucs["picker"] < aucs[shallow] < aucs["oracle"]
    assert _value(run.metric(shallow, "delong_p")) < 0.01
    mispick = run.metric(
        shallow, "failure_rate_change.mispick", slice_column="acceptance", slice_value="0.8000"
    )
    assert mispick.value is not None and mispick.value < 0
