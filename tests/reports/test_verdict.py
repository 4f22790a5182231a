"""The verdict on a run with real branches (tests/reports/_synthetic.py): better, worse and not
distinguishable in words with Holm's correction, relative changes with intervals, the power
sentence computed from the stored variances, slices flagged worse only when significant."""

from __future__ import annotations

import re
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest

from pickeval.metrics.delong import delong_covariance, delong_test
from pickeval.metrics.multiple import holm_adjust
from pickeval.metrics.power import PairVariance, detectable_difference
from pickeval.reports import RunRows
from pickeval.reports.html import render_html
from pickeval.reports.slices import slice_section
from pickeval.reports.verdict import failures_accepted, verdict_lines, verdicts

from ._synthetic import (
    BASELINE,
    BETTER,
    SAME,
    WORSE,
    synthetic_report,
    synthetic_run,
    synthetic_table,
    table_titled,
)

if TYPE_CHECKING:
    from pickeval.reports import Report
    from pickeval.reports.cards import ModelCard
    from pickeval.reports.scores import RunScores

MODELS = [BASELINE, BETTER, WORSE, SAME]


@pytest.fixture(scope="module")
def run() -> tuple[RunRows, list[ModelCard], RunScores]:
    return synthetic_run()


@pytest.fixture(scope="module")
def report(run: tuple[RunRows, list[ModelCard], RunScores]) -> Report:
    return synthetic_report(run)


def test_each_model_gets_its_word_with_holm_over_the_models_compared(
    run: tuple[RunRows, list[ModelCard], RunScores],
) -> None:
    rows, _, scores = run
    found = {v.model_id: v for v in verdicts(rows, MODELS)}
    assert {m: v.word for m, v in found.items()} == {
        BETTER: "better",
        WORSE: "worse",
        SAME: "not distinguishable",
    }
    # the p-values are DeLong's on the stored picks; Holm's adjustment over the three
    raw = [delong_test(scores.labels, scores.scores[m], scores.scores[BASELINE]).p_value for m in found]
    assert [v.p for v in found.values()] == pytest.approx(raw, rel=1e-12)
    assert [v.p_holm for v in found.values()] == pytest.approx(holm_adjust(raw).tolist(), rel=1e-12)
    assert all(v.n_compared == 3 for v in found.values())


def test_the_detectable_difference_is_pprocs_formula_on_the_stored_variances(
    run: tuple[RunRows, list[ModelCard], RunScores],
) -> None:
    rows, _, scores = run
    same = next(v for v in verdicts(rows, MODELS) if v.model_id == SAME)
    cov = delong_covariance(
        scores.labels, np.stack((scores.scores[BASELINE], scores.scores[SAME]))
    ).covariance
    expected = detectable_difference(
        PairVariance(cov[0, 0], cov[1, 1], cov[0, 1], n_cases=100), sig_level=0.05 / 3, power=0.8
    )
    assert same.detectable == pytest.approx(expected, rel=1e-9)
    assert same.power is not None and same.power < 0.8  # the twin's tiny difference: low power


def test_the_first_screen_says_it_in_words(
    report: Report, run: tuple[RunRows, list[ModelCard], RunScores]
) -> None:
    failures = int((~run[2].labels).sum())
    lines = report.headline
    assert lines[0] == f"1200 test picks ({1200 - failures} successes, {failures} failures)"
    assert (
        lines[1]
        == "Against the baseline picker (DeLong's paired test, Holm-corrected over 3 models, level 0.05):"
    )
    assert re.match(
        r"shallow is better than picker: ΔAUC \+0\.\d{3} "
        r"\(95% paired scene bootstrap \+0\.\d{3} to \+0\.\d{3}\), p ",
        lines[2],
    )
    assert lines[3].startswith("negated picker is worse than picker: ΔAUC -0.")
    assert lines[4].startswith("picker twin is not distinguishable from picker: ΔAUC ")
    # at the operating point: failures accepted, and the expensive codes with change and interval
    assert re.search(r"at 80% acceptance, failures accepted \d+ vs \d+ \(\+\d+%\)", lines[3])
    assert re.search(r"multipick \+\d+% \(95% \+\d+% to \+\d+%\)", lines[3]), lines[3]
    assert re.search(r"multipick -\d+% \(95% -\d+% to [-+]\d+%\)", lines[2]), lines[2]
    # the power of the comparison, in one sentence
    power = re.fullmatch(
        r"With (\d+) test failures \((\d+) successes\), only an AUC difference above (0\.00\d+) \(picker "
        r"twin\) to (0\.\d\d) \(negated picker\) would be seen 80% of the time \(two-sided level 0\.0167;"
        r" .*pROC's power\.roc\.test\)\.",
        lines[5],
    )
    assert power is not None, lines[5]
    assert power.groups()[:2] == (str(failures), str(1200 - failures))
    # the first section: the same verdicts in a table, with the codes in their own columns
    assert report.sections[0].title == "Verdict"
    table = table_titled(report, "Against picker")
    assert [r[1] for r in table.rows] == ["better", "worse", "not distinguishable"]
    assert table.flags == ("best", "worse", "")
    for code in ("multipick", "mispick", "amnesty"):
        cells = [row[table.columns.index(code)] for row in table.rows]
        assert all(re.fullmatch(r"[-+]\d+% \(95% .+\)", c) for c in cells), cells
    assert "vs" in table.rows[1][table.columns.index("failures accepted at 80%")]


def test_no_model_better_says_none_is_distinguishable(
    run: tuple[RunRows, list[ModelCard], RunScores],
) -> None:
    rows, _, _ = run
    lines = verdict_lines(rows, [BASELINE, SAME])
    assert (
        lines[0] == "No model is distinguishable from the baseline picker (DeLong's paired test, level 0.05)."
    )
    # one model compared: no correction, and the power at the plain level
    assert "Holm" not in lines[1] and "two-sided level 0.05;" in lines[2]


def test_slices_are_flagged_worse_only_when_significant_and_small_ones_fold(
    run: tuple[RunRows, list[ModelCard], RunScores],
) -> None:
    rows, _, _ = run
    section = slice_section(rows, MODELS)
    assert section is not None
    (table,) = section.tables
    # the negated picker is worse everywhere; in the hard slice shallow's score says nothing
    assert [r[0] for r in table.rows] == ["hard", "easy", "too few (2)"]
    assert table.flags == ("worse", "worse", "small")
    assert table.rows[0][-1].startswith("negated picker worse than baseline (Holm-adjusted p")
    assert table.rows[-1][-1].startswith("tiny-a (") and "tiny-b (" in table.rows[-1][-1]
    shallow = table.columns.index("ΔAUC shallow")
    assert float(table.rows[0][shallow]) < -0.1
    # shallow is below the baseline only in the hard slice, and flagged there; the twin never
    assert float(table.rows[1][shallow]) > 0
    assert all("twin" not in row[-1] for row in table.rows)
    assert slice_section(rows, [BASELINE, SAME]) is not None
    (twin_only,) = slice_section(rows, [BASELINE, SAME]).tables  # type: ignore[union-attr]
    assert set(twin_only.flags) <= {"", "small"}
    (shallow_only,) = slice_section(rows, [BASELINE, BETTER]).tables  # type: ignore[union-attr]
    assert shallow_only.flags == ("worse", "", "small") and shallow_only.rows[0][0] == "hard"


def test_the_relative_changes_really_run(report: Report) -> None:
    changes = table_titled(
        report, "Relative change in failures against picker across acceptance rates: negated"
    )
    cells = [c for row in changes.rows for c in row[1:]]
    with_interval = [c for c in cells if re.fullmatch(r"[-+]\d+% \(.+\)", c)]
    assert len(with_interval) > 20
    # the negated picker accepts the baseline's rejects: more failures of every code at 50% acceptance
    half = next(row for row in changes.rows if row[0] == "50%")
    codes = dict(zip(changes.columns[1:], half[1:], strict=True))
    assert all(codes[c].startswith("+") for c in ("multipick", "mispick", "amnesty", "drop_in_tote"))
    # codes no pick of the run failed with get no column, only a word in the note
    assert "damage" not in changes.columns and changes.note.endswith("left out: no_pick, damage.")


def test_figures_made_for_rare_failures(report: Report) -> None:
    names = [f.name for f in report.figures]
    assert names[:4] == ["roc", "pr", "histograms", "calibration"]
    pr = next(f for f in report.figures if f.name == "pr")
    assert "failure as the positive class" in pr.caption
    calibration = next(f for f in report.figures if f.name == "calibration").svg.decode()
    assert "quantile" in next(f for f in report.figures if f.name == "calibration").caption
    assert re.search(r"\d+ \(\d+ f\)", calibration)  # each bin's count written beside it
    breakdown = next(f for f in report.figures if f.name == "breakdown")
    assert breakdown.caption.endswith("(never for no_pick, damage).")  # no such failures: not drawn
    page = render_html(report)
    assert page.count('<tr class="worse">') >= 2  # the verdict row and the hard slice


def test_power_is_not_invented_for_runs_without_variances() -> None:
    table = synthetic_table(n_replicates=20)
    older = RunRows(table.filter(pc.invert(pc.is_in(table["metric"], pa.array(["auc_variance"])))))
    (verdict,) = [v for v in verdicts(older, MODELS) if v.model_id == BETTER]
    assert verdict.detectable is None and verdict.power is None and verdict.word == "better"
    assert "stores no DeLong variances" in verdict_lines(older, MODELS)[-1]


def test_relative_changes_print_the_stored_estimate_inside_its_interval(
    run: tuple[RunRows, list[ModelCard], RunScores], report: Report
) -> None:
    rows, _, _ = run
    number = r"([-+]\d+)%"
    for mid, name in ((BETTER, "shallow"), (WORSE, "negated picker")):
        table = table_titled(report, f"Failures among accepted picks at 80% acceptance: {name} vs picker")
        for row in table.rows:
            if row[0].startswith("too few"):
                continue
            stored = rows.get(
                mid, f"failure_rate_change.{row[0]}", slice_column="acceptance", slice_value="0.8000"
            )
            assert stored is not None and stored.value is not None
            assert stored.low is not None and stored.high is not None
            estimate = re.fullmatch(number, row[4])
            bounds = re.fullmatch(r"([-+]\d+\.\d)%–([-+]\d+\.\d)%", row[5])
            assert estimate is not None and bounds is not None, row
            assert int(estimate.group(1)) == round(stored.value * 100)
            low, high = (float(b) for b in bounds.groups())
            assert low <= stored.value * 100 <= high  # the interval around its estimate
            assert low == pytest.approx(stored.low * 100, abs=0.05)
            assert high == pytest.approx(stored.high * 100, abs=0.05)
            # the negated picker lets more of every code through; shallow fewer multipicks
            if mid == WORSE:
                assert low > 0
    verdict = table_titled(report, "Against picker")
    for row in verdict.rows:
        for code in ("multipick", "mispick", "amnesty"):
            found = re.fullmatch(rf"{number} \(95% {number} to {number}\)", row[verdict.columns.index(code)])
            assert found is not None
            change, lowest, highest = (int(g) for g in found.groups())
            assert lowest <= change <= highest


def _with_operating_fp(table: pa.Table, fp: dict[str, float]) -> RunRows:
    """The synthetic run's rows with the failures accepted at the operating point replaced."""
    records = table.to_pylist()
    for record in records:
        if record["metric"] == "at_baseline_acceptance.fp" and record["model_id"] in fp:
            record["value"] = fp[record["model_id"]]
    return RunRows(pa.Table.from_pylist(records, schema=table.schema))


def test_failures_accepted_under_the_minimum_are_too_few_to_tell_not_a_percentage() -> None:
    table = synthetic_table()
    few = _with_operating_fp(table, {BASELINE: 4.0, BETTER: 5.0})
    assert failures_accepted(few, BETTER) == "5 vs 4 (too few to tell)"
    # ten together (the failure codes' minimum) gets its change
    enough = _with_operating_fp(table, {BASELINE: 4.0, BETTER: 6.0})
    assert failures_accepted(enough, BETTER) == "6 vs 4 (+50%)"
    lines = verdict_lines(few, MODELS)
    better_line = next(line for line in lines if line.startswith(f"{few.names[BETTER]} is"))
    assert "failures accepted 5 vs 4 (too few to tell)" in better_line
    assert "+25%" not in better_line
