"""The README's main job: `pickeval.demo.demo` runs every step on the embedded synthetic cell and
``pickeval demo`` prints it (here ``--quick``: the same path on a few hundred scenes); the full run's
size comes from a power computation on the information audit's numbers."""

from __future__ import annotations

import math
import re
from statistics import NormalDist
from typing import TYPE_CHECKING

import pyarrow as pa
import pytest
from rich.console import Console
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.cli.demo import class_table
from pickeval.demo import AUDIT, FULL, QUICK, STEPS, DemoStep, Verdict, demo, plan_of
from pickeval.errors import EXIT_USAGE, ConfigError
from pickeval.lake import Lake
from pickeval.schemas.results import RESULT_TABLES

if TYPE_CHECKING:
    from pathlib import Path

runner = CliRunner()


@pytest.mark.slow
def test_the_demo_runs_every_step_and_the_command_prints_it(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    heard: list[DemoStep] = []
    result = demo(out, quick=True, on_step=heard.append)
    # every step is heard starting, then done with what it produced, in order
    assert [s.number for s in heard if s.result is None] == [1, 2, 3, 4, 5, 6, 6, 7, 8]
    assert sorted({s.number for s in heard if s.result is not None}) == list(range(1, STEPS + 1))
    lake = Lake(out / "lake")
    assert lake.table("picks").num_rows == 500 == sum(c.scenes for c in result.cells)
    assert lake.table("predictions", schema=RESULT_TABLES["predictions"]).num_rows > 0
    assert [m.name for m in result.models] == ["shallow", "deep"]
    assert all(m.checkpoint is not None and m.checkpoint.is_dir() for m in result.models)
    assert result.failure_by_class.column("n_picks").to_pylist() and result.split.roles["test"] > 0
    # the verdicts: each trained model against the picker, read from the run's own rows
    assert [v.model for v in result.verdicts] == ["shallow", "deep-tiny"]
    verdict = result.verdict
    assert verdict is not None and verdict.planned and verdict.planned_power is None  # quick: not sized
    shallow = next(m for m in result.run.models if m.name == "shallow")
    assert verdict.p_value == result.run.metric(shallow.model_id, "delong_p").value
    assert (verdict.test_picks, verdict.test_failures) == (result.run.n, result.run.n_failure)
    table = result.to_arrow()
    assert table.column("model").to_pylist() == ["shallow", "deep-tiny"]
    assert table.column("outcome").to_pylist()[0] == verdict.outcome
    page = result.report_html.read_text()
    assert page.startswith("<!DOCTYPE html>") and page.count("<img ") >= 5
    assert result.report_md.read_text().startswith("# Model comparison")

    # The command on the same folder: the same logs are skipped, the same models trained, nothing
    # doubled, the same evaluation found stored; the verdicts, then the report's path, come last.
    printed = runner.invoke(app, ["demo", "--quick", "--out", str(out)])
    assert printed.exit_code == 0, printed.output
    for step in range(1, STEPS + 1):
        assert f"{step}/{STEPS} " in printed.output
    assert "2 already in the lake" in printed.output
    assert lake.table("picks").num_rows == 500
    assert "(already stored)" in printed.output
    names = re.findall(r"^(picker|shallow|deep-tiny|oracle)\s+0\.\d{3}", printed.output, flags=re.M)
    assert names == ["picker", "shallow", "deep-tiny", "oracle"]
    assert "6/8 trained the deep model into" in printed.output
    assert "failures among accepted picks at 80% acceptance, shallow vs picker" in printed.output
    lines = printed.output.rstrip().splitlines()
    assert lines[-1] == f"report: {(out / 'report.html').resolve()} (Markdown: {out / 'report.md'})"
    assert lines[-3].startswith("verdict: shallow is ") and "DeLong p" in lines[-3]
    assert "the planned comparison, on a run too small to be sized for it" in lines[-3]
    assert lines[-2].startswith("verdict: deep-tiny is ") and "secondary" in lines[-2]
    assert printed.output.startswith("planned: about 125 test picks")
    # the class table's numbers are formatted, not 17-digit doubles
    assert not re.search(r"\d\.\d{6,}", printed.output)


def test_the_class_table_prints_percentages_of_three_digits() -> None:
    rows = pa.Table.from_pylist(
        [
            {
                "target_class": "plush",
                "n_picks": 1234,
                "n_failures": 3,
                "failure_rate": 0.10714285714285714,
                "failure_rate_low": 0.0371183668293,
                "failure_rate_high": 0.27195851548672156,
            },
            {
                "target_class": "irregular",
                "n_picks": 23,
                "n_failures": 0,
                "failure_rate": 0.0,
                "failure_rate_low": 0.0,
                "failure_rate_high": 0.1431166184504268,
            },
        ]
    )
    console = Console(width=120, record=True)
    console.print(class_table(rows))
    text = console.export_text()
    assert re.search(r"plush\s+│\s+1,234\s+│\s+3\s+│\s+10\.7 %\s+│\s+3\.71–27\.2 %", text), text
    assert re.search(r"irregular .* 0 %\s+│\s+0–14\.3 %", text), text
    assert "0.107" not in text and "0.0371" not in text


def test_the_full_size_is_the_smallest_with_the_planned_power() -> None:
    """The full demo's size follows from the audit's numbers (docs/testbed.md)."""
    planned = FULL.power()
    assert planned.power is not None and planned.power >= 0.95
    smaller = FULL.with_scenes(FULL.scenes - 100).power()
    assert smaller.power is not None and smaller.power < 0.95
    assert FULL.rule.strategy == "tote" and FULL.cells == 2
    # The power, from the audit's intervals by hand: per-failure variances, covariance 0, Obuchowski
    # & McClish's formula at a two-sided 0.01.
    z = NormalDist().inv_cdf
    var_picker = ((0.727 - 0.653) / (2 * z(0.975))) ** 2
    var_model = ((0.843 - 0.781) / (2 * z(0.975))) ** 2
    audit_failures = 2520 / 10.6
    failures = FULL.scenes * 2 * 0.6 / 10.6
    training = FULL.scenes * 2 * 0.3
    assert training >= 1170  # on the audit's learning curve: 0.792 at 1,170 training picks
    delta = 0.792 - 0.690 if training < 2340 else 0.802 - 0.690
    v0, va = 2 * var_picker * audit_failures, (var_picker + var_model) * audit_failures
    by_hand = NormalDist().cdf((math.sqrt(failures) * delta - z(0.995) * math.sqrt(v0)) / math.sqrt(va))
    assert planned.power == pytest.approx(by_hand, rel=1e-9)
    assert planned.test_failures == pytest.approx(failures)
    assert "power 9" in planned.line() and "DeLong at p < 0.01" in planned.line()


def test_a_plan_below_the_audit_curve_is_not_sized() -> None:
    assert AUDIT.expected_difference(1169) is None
    assert AUDIT.expected_difference(2340) == pytest.approx(0.802 - 0.690)
    planned = QUICK.power()
    assert planned.power is None and "not sized to decide" in planned.line()
    assert plan_of(scenes=1200).scenes == 1200 and plan_of(quick=True).scenes == QUICK.scenes


def _verdict(difference: float, p: float) -> Verdict:
    return Verdict("shallow", "picker", 0.8, 0.8 - difference, difference, difference - 0.05,
                   difference + 0.05, p, 0.01, 3000, 280, planned=True, planned_power=0.96)  # fmt: skip


def test_a_verdict_says_better_worse_or_not_distinguishable() -> None:
    assert _verdict(0.1, 0.001).outcome == "better"
    assert _verdict(-0.1, 0.001).outcome == "worse"
    assert _verdict(0.1, 0.01).outcome == "not distinguishable"  # at the level: not below it
    line = _verdict(0.1, 2e-6).line()
    assert line.startswith("verdict: shallow is better than the picker: AUC 0.800 vs 0.700")
    assert "difference +0.100 (95% DeLong interval +0.050 to +0.150), DeLong p 2.0e-06 < 0.01" in line
    assert "on 3,000 test picks (280 failures; the planned comparison, sized for power 96%)" in line


def test_the_demo_refuses_too_few_scenes() -> None:
    result = runner.invoke(app, ["demo", "--scenes", "50"])
    assert result.exit_code == EXIT_USAGE
    assert "at least 1000" in result.output and "tote split too few totes" in result.output
    quick = runner.invoke(app, ["demo", "--quick", "--scenes", "50"])
    assert quick.exit_code == EXIT_USAGE and "at least 150 with --quick" in quick.output
    with pytest.raises(ConfigError, match="--scenes 50"):
        demo("unused", scenes=50)
