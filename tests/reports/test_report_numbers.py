"""The report's numbers against independent computations on the synthetic run's own picks
(tests/reports/_synthetic.py: 1,200 picks, 300 failures, every slice and relative-change branch real).

Relative changes: every printed cell against the stored estimate and interval, and "too few" exactly
where a naive count of accepted failures (model and baseline together) is under the threshold.
Slices: AUCs and ΔAUCs against scikit-learn on the slice's picks, worse-than-baseline rows first with
the largest drop first.
"""

from __future__ import annotations

import math
import re
from typing import TYPE_CHECKING

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from pickeval.reports.numbers import percent
from pickeval.reports.sections import MIN_FAILURES_FOR_INTERVAL
from pickeval.schemas.outcomes import Outcome

from ._synthetic import (
    BASELINE,
    BETTER,
    WORSE,
    synthetic_regions,
    synthetic_report,
    synthetic_run,
    table_titled,
)

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from pickeval.reports import Report, RunRows
    from pickeval.reports.cards import ModelCard
    from pickeval.reports.scores import RunScores

NAMES = {BETTER: "shallow", WORSE: "negated picker"}
_CELL = re.compile(r"([-+]\d+)% \(([-+]\d+\.\d)%–([-+]\d+\.\d)%\)")


@pytest.fixture(scope="module")
def run() -> tuple[RunRows, list[ModelCard], RunScores]:
    return synthetic_run()


@pytest.fixture(scope="module")
def report(run: tuple[RunRows, list[ModelCard], RunScores]) -> Report:
    return synthetic_report(run)


def _accepted_failures(
    score: NDArray[np.float64], outcomes: NDArray[np.int64], rate: float, code: str
) -> int:
    """Sort, accept the top share (ties at the cut accepted together), count the code's failures."""
    n_accept = math.ceil(rate * score.size - 1e-9)
    threshold = np.sort(score)[::-1][n_accept - 1]
    return int(np.sum((score >= threshold) & (outcomes == Outcome[code.upper()].value)))


@pytest.mark.parametrize("model", [BETTER, WORSE])
def test_every_relative_change_cell_is_its_stored_number_or_too_few_by_a_naive_count(
    run: tuple[RunRows, list[ModelCard], RunScores], report: Report, model: str
) -> None:
    rows, _, scores = run
    table = table_titled(
        report, f"Relative change in failures against picker across acceptance rates: {NAMES[model]}"
    )
    value_of = {percent(float(v), 0): v for v in rows.slice_values("acceptance")}
    checked = few = 0
    for row in table.rows:
        if row[0] not in value_of:  # the folded line of rates where every code is too few
            assert table.flag(table.rows.index(row)) == "small"
            continue
        value = value_of[row[0]]
        for code, cell in zip(table.columns[1:], row[1:], strict=True):
            together = sum(
                _accepted_failures(scores.scores[m], scores.outcomes, float(value), code)
                for m in (model, BASELINE)
            )
            if together < MIN_FAILURES_FOR_INTERVAL:
                assert cell == f"too few ({together})", (row[0], code, cell)
                few += 1
                continue
            stored = rows.get(
                model, f"failure_rate_change.{code}", slice_column="acceptance", slice_value=value
            )
            assert stored is not None and stored.value is not None, (row[0], code)
            assert stored.low is not None and stored.high is not None
            found = _CELL.fullmatch(cell)
            assert found is not None, (row[0], code, cell)
            estimate, low, high = int(found.group(1)), float(found.group(2)), float(found.group(3))
            assert estimate == round(stored.value * 100)
            assert low == pytest.approx(stored.low * 100, abs=0.05)
            assert high == pytest.approx(stored.high * 100, abs=0.05)
            assert low <= stored.value * 100 <= high
            checked += 1
    assert checked > 20 and few > 0  # both branches run


def test_the_negated_picker_lets_more_failures_through_and_shallow_fewer(report: Report) -> None:
    """The direction of a change is the model's against the baseline's, not the other way round."""
    for model, sign in ((WORSE, 1), (BETTER, -1)):
        table = table_titled(
            report, f"Relative change in failures against picker across acceptance rates: {NAMES[model]}"
        )
        half = dict(zip(table.columns[1:], next(r for r in table.rows if r[0] == "50%")[1:], strict=True))
        for code in ("multipick", "mispick"):
            found = _CELL.fullmatch(half[code])
            assert found is not None, half
            assert sign * int(found.group(1)) > 0, (model, code, half[code])
            if model == WORSE:  # more of each, and clearly so
                assert float(found.group(2)) > 0, half[code]


def _slice_auc(scores: RunScores, model: str, region: NDArray[np.str_], value: str) -> float:
    inside = region == value
    return float(roc_auc_score(scores.labels[inside], scores.scores[model][inside]))


def test_slice_aucs_and_worse_first_ordering_match_an_independent_computation(
    run: tuple[RunRows, list[ModelCard], RunScores], report: Report
) -> None:
    _, _, scores = run
    region = synthetic_regions()
    table = table_titled(report, "Target class")
    worse = [k for k in range(len(table.rows)) if table.flag(k) == "worse"]
    assert len(worse) >= 2  # the hard slice (shallow and the negated picker) and the easy one
    rank = {"worse": 0, "": 1, "small": 2}
    order = [rank[table.flag(k)] for k in range(len(table.rows))]
    assert order == sorted(order)
    deltas = {m: table.columns.index(f"ΔAUC {name}") for m, name in NAMES.items()}
    drops = []
    for k, row in enumerate(table.rows):
        if table.flag(k) == "small":
            continue
        value = row[0]
        inside = region == value
        assert int(row[1]) == int(inside.sum())
        assert int(row[3]) == int((~scores.labels[inside]).sum())
        base = _slice_auc(scores, BASELINE, region, value)
        assert float(row[table.columns.index("AUC picker")]) == pytest.approx(base, abs=5e-4)
        for model, column in deltas.items():
            expected = _slice_auc(scores, model, region, value) - base
            assert float(row[column]) == pytest.approx(expected, abs=5e-4), (value, model)
        if k in worse:
            named = next(m for m, name in NAMES.items() if row[-1].startswith(f"{name} worse than baseline"))
            assert float(row[deltas[named]]) < 0
            drops.append(min(float(row[c]) for c in deltas.values()))
    assert drops == sorted(drops)  # the largest drop first
