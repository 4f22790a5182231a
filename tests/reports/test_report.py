"""Comparison reports of 1, 2 and 3 models against the picker: what they hold, matching the stored
rows; HTML and Markdown carrying the same numbers; the files and figures written."""

from __future__ import annotations

import re
from datetime import UTC, datetime
from html.parser import HTMLParser
from typing import TYPE_CHECKING

import pyarrow as pa
import pytest
from typer.testing import CliRunner

from pickeval.cli import app
from pickeval.errors import ConfigError
from pickeval.evaluate import read_run
from pickeval.lake import Lake
from pickeval.reports import RunRows, build_report, find_run, report_from_rows, write_report
from pickeval.reports.cards import model_card
from pickeval.reports.html import render_html
from pickeval.reports.markdown import render_markdown
from pickeval.reports.slices import slice_section
from pickeval.schemas.results import EVALUATIONS

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate import EvaluationRun
    from pickeval.reports import Report, Table

runner = CliRunner()
SECTIONS = [
    "Verdict",
    "Data",
    "Models",
    "Curves",
    "Operating point",
    "Failure breakdown",
    "Slices",
    "Model cards",
]


def _table(report: Report, title: str) -> Table:
    return next(t for s in report.sections for t in s.tables if t.title.startswith(title))


def _facts(table: Table) -> dict[str, str]:
    return {row[0]: row[1] for row in table.rows}


def _column(table: Table, name: str) -> list[str]:
    k = table.columns.index(name)
    return [row[k] for row in table.rows]


def test_a_report_of_one_model_holds_every_section_with_the_stored_numbers(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
) -> None:
    lake, run = evaluated_lake
    report = build_report(lake, [shallow_checkpoint])
    assert [s.title for s in report.sections] == SECTIONS
    assert run.run_id in report.subtitle  # the stored run, not a new one: nothing was recomputed
    models = _table(report, "Models")
    assert _column(models, "model") == ["picker (baseline)", "shallow"]
    shallow = run.models[1].model_id
    for k, mid in enumerate(["picker", shallow]):
        auc = run.metric(mid, "auc", method="delong")
        boot = run.metric(mid, "auc", method="scene_bootstrap")
        assert models.rows[k][1] == f"{auc.value:.3f}"
        assert models.rows[k][2] == f"{boot.low:.3f}–{boot.high:.3f}"
    assert _column(models, "p (DeLong)")[1] == f"{run.metric(shallow, 'delong_p').value:.2g}"
    assert _column(models, "Brier")[0] == "n/a"  # the picker's score is no probability
    # the breakdown figure only where some code has enough accepted failures for a change
    names = {f.name for f in report.figures}
    assert {"roc", "pr", "histograms", "calibration", "confusion"} <= names
    assert names <= {"roc", "pr", "histograms", "calibration", "confusion", "breakdown"}
    lake_table = _table(report, "Lake")
    assert _facts(lake_table)["picks"] == "300" and _facts(lake_table)["cells"] == "2"
    splits = _table(report, "Split sizes")
    assert sum(int(n) for n in _column(splits, "picks")) == 300
    assert report.headline[0].startswith(f"{run.n} test picks")
    # the verdict, in words, comes next: the rule, then the model's line
    assert report.headline[1].startswith(("Against the baseline picker (", "No model is distinguishable"))
    assert report.headline[2].startswith("shallow is ")
    # every interval of the headline names how it was made: the per-model AUC and the paired ΔAUC
    picker_line = next(line for line in report.headline if line.startswith("picker: AUC"))
    assert "(95% scene bootstrap " in picker_line and picker_line.endswith(" baseline")
    shallow_line = next(line for line in report.headline if line.startswith("shallow: AUC"))
    assert "(95% scene bootstrap " in shallow_line and "(95% paired scene bootstrap " in shallow_line
    # the ΔAUC interval reads as the verdict line writes it ("-0.216 to +0.236", never "-0.216–+0.236")
    paired = re.search(r"\(95% paired scene bootstrap ([^)]*)\)", shallow_line)
    assert paired is not None and re.fullmatch(r"[+-]\d\.\d{3} to [+-]\d\.\d{3}", paired.group(1))
    verdict = next(line for line in report.headline if line.startswith("shallow is "))
    assert paired.group(1) in verdict
    card = _table(report, "Model card: shallow")
    assert _facts(card)["model id (checkpoint content hash)"] == shallow
    assert _facts(card)["trained on this lake's data as it is now"] == "yes"


def test_a_report_of_two_models_shows_their_operating_points_and_failures(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
) -> None:
    lake, run = evaluated_lake
    report = build_report(lake, [shallow_checkpoint, "oracle"])
    confusion = _table(report, "Confusion at the operating point")
    assert _column(confusion, "model") == ["picker", "shallow", "oracle"]
    for row, model in zip(confusion.rows, run.models, strict=True):
        stored = [
            run.metric(model.model_id, f"at_baseline_acceptance.{q}").value for q in ("tp", "fp", "tn", "fn")
        ]
        assert [float(c) for c in row[3:7]] == stored
        assert sum(v or 0.0 for v in stored) == run.n
    failures = [t for s in report.sections for t in s.tables if t.title.startswith("Failures among")]
    assert [t.title.split(": ")[1] for t in failures] == ["shallow vs picker", "oracle vs picker"]
    # every code is listed: with a row of its own, or among the codes too rare to compare
    codes = ("multipick", "mispick", "amnesty", "drop_in_tote", "no_pick", "damage")
    for table in failures:
        own = [r[0] for k, r in enumerate(table.rows) if table.flag(k) != "small"]
        folded = "; ".join(r[-1] for k, r in enumerate(table.rows) if table.flag(k) == "small")
        assert all(c in own or re.search(rf"\b{c} \d+ vs \d+", folded) for c in codes), table.rows
        assert sum(table.flag(k) == "small" for k in range(len(table.rows))) <= 1  # one line at most
    grid = _table(report, "Failure rate among accepted picks across acceptance rates")
    assert grid.columns == ("acceptance", "picker", "shallow", "oracle") and len(grid.rows) >= 20
    changes = [t for s in report.sections for t in s.tables if t.title.startswith("Relative change")]
    assert [t.title.rsplit(": ", 1)[1] for t in changes] == ["shallow", "oracle"]
    for table in changes:
        # a rate of its own where some code has enough failures; the others share one line
        assert sum(table.flag(k) == "small" for k in range(len(table.rows))) <= 1
        assert len(table.rows) <= len(grid.rows)
        assert all(
            re.fullmatch(r"too few( \(\d+\)| for every code)?|[-+]\d+% \(.+\)|n/a", c)
            for row in table.rows
            for c in row[1:]
        )


def test_a_report_of_three_models_names_two_models_of_one_kind_apart(
    four_model_lake: tuple[Path, list[Path | str]],
) -> None:
    lake, models = four_model_lake
    report = build_report(lake, models)
    names = _column(_table(report, "Models"), "model")
    assert len(names) == 4 and names[0] == "picker (baseline)" and "oracle" in names
    shallow_names = [n for n in names if n.startswith("shallow")]
    assert len(shallow_names) == 2 and len(set(shallow_names)) == 2  # "shallow <hash>" each
    assert len(next(s for s in report.sections if s.title == "Model cards").tables) == 4
    for table in next(s for s in report.sections if s.title == "Slices").tables:
        rank = {"worse": 0, "": 1, "small": 2}
        order = [rank[table.flag(k)] for k in range(len(table.rows))]
        assert order == sorted(order)  # worse than the baseline first, small slices last
    # This small lake has no slice where a model is significantly worse; the rows of such slices are
    # checked on runs that have them: test_report_numbers.py (the synthetic run) and the stored rows
    # of test_slices_worse_than_the_baseline_come_first_and_small_ones_last.


def test_a_report_needs_the_rows_of_its_models(evaluated_lake: tuple[Path, EvaluationRun]) -> None:
    lake, run = evaluated_lake
    rows = RunRows(read_run(lake, run.run_id))
    cards = [model_card("picker"), model_card("oracle")]
    assert report_from_rows(rows, cards).sections
    from pickeval.reports.cards import ModelCard

    with pytest.raises(ConfigError, match="no rows of model"):
        report_from_rows(rows, [*cards, ModelCard("0" * 64, "ghost", "shallow")])
    assert find_run(Lake(lake), ["ghost"], "picker") is None


class _Text(HTMLParser):
    """The visible text of a page (image data left out)."""

    def __init__(self) -> None:
        super().__init__()
        self.parts: list[str] = []
        self._skip = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self._skip += tag in ("style", "title")

    def handle_endtag(self, tag: str) -> None:
        self._skip -= tag in ("style", "title")

    def handle_data(self, data: str) -> None:
        if not self._skip:
            self.parts.append(data)


_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e-?\d+)?%?")


def test_html_and_markdown_carry_the_same_numbers(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    lake, _ = evaluated_lake
    report = build_report(lake, [shallow_checkpoint, "oracle"])
    page = _Text()
    page.feed(render_html(report))
    markdown = render_markdown(report)
    # figure captions and image links aside, every number of one is a number of the other, in order
    markdown_text = re.sub(r"_Figure: .*?_", "", markdown)
    html_text = "\n".join(page.parts)
    for caption in {f.caption for f in report.figures}:
        html_text = html_text.replace(caption, "")
    html_numbers = _NUMBER.findall(html_text)
    markdown_numbers = _NUMBER.findall(markdown_text)
    assert len(html_numbers) > 300
    assert html_numbers == markdown_numbers
    written = write_report(report, tmp_path / "out" / "report.md", fmt="md", figures=tmp_path / "figures")
    assert len(written) == 1 + len(report.figures)
    text = (tmp_path / "out" / "report.md").read_text()
    assert "![ROC curves" in text and "(../figures/roc.png)" in text
    for path in written[1:]:
        assert path.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")


def test_the_html_page_is_self_contained(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
) -> None:
    lake, _ = evaluated_lake
    report = build_report(lake, [shallow_checkpoint])
    page = render_html(report)
    assert "<script" not in page and "http://" not in page.replace("http://www.w3.org", "")
    sources = re.findall(r'<img src="([^"]+)"', page)
    assert len(sources) == len(report.figures) >= 5 and all(
        s.startswith("data:image/svg+xml;base64,") for s in sources
    )
    assert "@media print" in page


def test_the_report_command_writes_the_page_and_prints_the_headline(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    lake, _ = evaluated_lake
    out = tmp_path / "report.html"
    args = ["report", "--lake", str(lake), "--models", str(shallow_checkpoint), "--models", "oracle"]
    result = runner.invoke(app, [*args, "--out", str(out), "--figures", str(tmp_path / "png")])
    assert result.exit_code == 0, result.output
    assert f"report: {out}" in result.output and "ΔAUC" in result.output
    assert out.read_text().startswith("<!DOCTYPE html>")
    assert len(list((tmp_path / "png").glob("*.png"))) >= 5
    assert f"figures: {len(list((tmp_path / 'png').glob('*.png')))} PNG files" in result.output
    markdown = runner.invoke(app, [*args, "--out", str(tmp_path / "r.md"), "--format", "md"])
    assert markdown.exit_code == 0, markdown.output
    assert (tmp_path / "r.md").read_text().startswith("# Model comparison")
    wrong = runner.invoke(app, [*args, "--out", str(tmp_path / "r.pdf"), "--format", "md"])
    assert wrong.exit_code == 2 and "cannot hold --format md" in wrong.output
    assert not (tmp_path / "r.pdf").exists()
    unknown = runner.invoke(app, [*args, "--out", str(tmp_path / "r.txt"), "--format", "docx"])
    assert unknown.exit_code == 2 and "--format 'docx'" in unknown.output


def _rows(records: list[dict[str, object]]) -> RunRows:
    base: dict[str, object] = {
        "run_id": "r1",
        "created_at": datetime(2026, 3, 2, tzinfo=UTC),
        "baseline_id": "picker",
        "split": "default",
        "role": "test",
        "method": "delong",
        "low": None,
        "high": None,
        "n": 40,
        "n_success": 20,
        "n_failure": 20,
        "cell_id": "_all",
        "date": "2026-03-02",
    }
    return RunRows(pa.Table.from_pylist([{**base, **r} for r in records], schema=EVALUATIONS))


def test_slices_worse_than_the_baseline_come_first_and_small_ones_last() -> None:
    records: list[dict[str, object]] = []
    for value, diff, p in (("a", 0.1, 0.03), ("b", -0.2, 0.001), ("d", -0.05, 0.4)):
        where = {"slice_column": "cell_id", "slice_value": value}
        records += [
            {**where, "model_id": "picker", "model_name": "picker", "metric": "auc", "value": 0.7},
            {**where, "model_id": "m", "model_name": "m", "metric": "auc", "value": 0.7 + diff},
            {**where, "model_id": "m", "model_name": "m", "metric": "auc_difference", "value": diff},
            {**where, "model_id": "m", "model_name": "m", "metric": "delong_p", "value": p},
        ]
    small = {
        "slice_column": "cell_id",
        "slice_value": "c",
        "method": "too_small",
        "value": None,
        "n_failure": 2,
    }
    records += [
        {**small, "model_id": "picker", "model_name": "picker", "metric": "auc"},
        {**small, "model_id": "m", "model_name": "m", "metric": "auc"},
    ]
    section = slice_section(_rows(records), ["picker", "m"])
    assert section is not None
    (table,) = section.tables
    # only b's drop is significant (Holm over the three slices: 0.003, 0.06, 0.4): d is lower, unflagged
    assert [row[0] for row in table.rows] == ["b", "a", "d", "too few (1)"]
    assert table.flags == ("worse", "", "", "small")
    assert (
        table.rows[0][-1] == "m worse than baseline (Holm-adjusted p 0.003)" and table.rows[0][-2] == "-0.200"
    )
    assert table.rows[2][-2] == "-0.050" and table.rows[2][-1] == ""
    assert table.rows[3][-1] == "c (20/2)"  # the small slices folded into one line


def test_a_slice_table_without_any_auc_is_one_line_of_counts() -> None:
    small = {"slice_column": "cell_id", "method": "too_small", "value": None, "n_failure": 2}
    records: list[dict[str, object]] = [
        {**small, "slice_value": v, "model_id": m, "model_name": m, "metric": "auc"}
        for v in ("c1", "c2")
        for m in ("picker", "m")
    ]
    section = slice_section(_rows(records), ["picker", "m"])
    assert section is not None
    (table,) = section.tables
    assert table.columns == ("slices", "successes/failures of each") and table.flags == ("small",)
    assert table.rows == (("too few (2)", "c1 (20/2); c2 (20/2)"),)
