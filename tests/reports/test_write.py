"""Writing a report: the format follows the file's suffix, a PDF is printed by headless Chromium
(or refused in one line without it), bins sort by number, model cards print counts as counts."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.errors import ConfigError
from pickeval.reports import report_from_rows, write_report
from pickeval.reports.cards import ModelCard, card_section
from pickeval.reports.stored import _order
from pickeval.reports.write import ReportWriteError, chromium, report_format

from ._synthetic import synthetic_run

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.reports import Report


@pytest.fixture(scope="module")
def report() -> Report:
    rows, cards, scores = synthetic_run(n_replicates=20)
    return report_from_rows(rows, cards, scores=scores)


def test_the_format_follows_the_suffix(tmp_path: Path) -> None:
    assert report_format(tmp_path / "r.pdf", None) == "pdf"
    assert report_format(tmp_path / "r.md", None) == "md"
    assert report_format(tmp_path / "r.html", None) == "html"
    assert report_format(tmp_path / "report", None) == "html"
    assert report_format(tmp_path / "r.html", "html") == "html"
    with pytest.raises(ConfigError, match=r"a \.pdf file cannot hold --format html"):
        report_format(tmp_path / "r.pdf", "html")
    with pytest.raises(ConfigError, match="choose one of html, md, pdf"):
        report_format(tmp_path / "r.x", "docx")


@pytest.mark.skipif(chromium() is None, reason="no chromium on PATH (.ci/run installs it)")
def test_a_pdf_is_a_pdf(report: Report, tmp_path: Path) -> None:
    out = tmp_path / "r.pdf"
    assert write_report(report, out) == [out]
    data = out.read_bytes()
    assert data.startswith(b"%PDF") and b"<html" not in data[:4096] and len(data) > 20_000


def test_without_chromium_a_pdf_is_refused_in_one_line(
    report: Report, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    with pytest.raises(ReportWriteError) as refused:
        write_report(report, tmp_path / "r.pdf")
    assert "\n" not in str(refused.value) and "Chromium" in str(refused.value)
    assert not (tmp_path / "r.pdf").exists()


def test_bins_named_by_numbers_sort_by_number() -> None:
    labels = [">= 0.5", "[0.2, 0.5)", "missing", "[0.05, 0.2)", "[0, 0.05)", "10.5-40", "2.5-10.5"]
    assert sorted(labels, key=_order) == [
        "[0, 0.05)",
        "[0.05, 0.2)",
        "[0.2, 0.5)",
        ">= 0.5",
        "2.5-10.5",
        "10.5-40",
        "missing",
    ]
    assert sorted(["box", "bag", "0.80", "0.05"], key=_order) == ["0.05", "0.80", "bag", "box"]


def test_model_cards_print_counts_as_counts_and_say_what_a_missing_version_means() -> None:
    card = ModelCard(
        "f" * 64,
        "shallow",
        "shallow",
        path="/ckpt",
        feature_set_version=3,
        crop_set_version=None,
        config="[model]\n" + "depth = 6  # " + "x" * 200,
        validation={"n": 91.0, "auc": 0.71234567},
    )
    section = card_section([card], {card.model_id: "shallow"}, fingerprint="")
    facts = {row[0]: row[1] for row in section.tables[0].rows}
    assert facts["validation n"] == "91" and facts["validation auc"] == "0.7123"
    assert facts["crop set version"] == "none (the model reads no crops)"
    assert facts["feature set version"] == "3"
    assert section.blocks[0][1].endswith("x" * 200)  # the config whole
