"""The report in a real browser: headless Chromium loads the page, every figure decodes, nothing is
logged as an error, and the page can be captured and printed."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.reports import build_report, report_from_rows, write_report
from tests.support.browser import chromium_path, open_page

from ._synthetic import synthetic_run

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.evaluate import EvaluationRun

needs_chromium = pytest.mark.skipif(
    chromium_path() is None, reason="no chromium on PATH: `apt-get install chromium` (.ci/run installs it)"
)


@needs_chromium
def test_chromium_shows_every_figure_and_logs_no_error(
    evaluated_lake: tuple[Path, EvaluationRun],
    shallow_checkpoint: Path,
    tmp_path: Path,
) -> None:
    lake, _ = evaluated_lake
    report = build_report(lake, [shallow_checkpoint, "oracle"])
    page = tmp_path / "report.html"
    write_report(report, page)
    check = open_page(page)
    assert check.title == report.title
    assert len(check.images) == len(report.figures) >= 5
    # the first screen gives the verdict in words and the power of the comparison
    screen = check.first_screen
    assert "shallow is " in screen and ("distinguishable from picker" in screen or "than picker" in screen)
    assert "DeLong's paired test" in screen and "Holm-corrected over 2 models" in screen
    assert "test failures" in screen and "would be seen 80% of the time" in screen
    assert check.images_loaded, check.images
    assert check.errors == []
    assert check.screenshot.startswith(b"\x89PNG") and len(check.screenshot) > 50_000
    (tmp_path / "screenshot.png").write_bytes(check.screenshot)
    assert check.pdf.startswith(b"%PDF")


@needs_chromium
def test_the_check_sees_a_broken_figure_and_a_logged_error(tmp_path: Path) -> None:
    page = tmp_path / "broken.html"
    page.write_text(
        '<!DOCTYPE html><html><head><title>broken</title></head><body><img src="data:image/png;base64,AAAA" '
        'alt="broken"><script>console.error("boom")</script></body></html>'
    )
    check = open_page(page)
    assert not check.images_loaded
    assert any("boom" in e for e in check.errors)


@needs_chromium
def test_the_first_screen_of_a_decided_comparison(tmp_path: Path) -> None:
    rows, cards, scores = synthetic_run(n_replicates=20)
    report = report_from_rows(rows, cards, scores=scores)
    page = tmp_path / "decided.html"
    write_report(report, page)
    check = open_page(page)
    assert check.images_loaded and check.errors == [] and len(check.images) == len(report.figures)
    screen = check.first_screen
    assert "shallow is better than picker" in screen
    assert "negated picker is worse than picker" in screen
    assert "picker twin is not distinguishable from picker" in screen
    assert "Holm-corrected over 3 models" in screen and "would be seen 80% of the time" in screen
    assert "multipick" in screen and "failures accepted" in screen
    (tmp_path / "decided.png").write_bytes(check.screenshot)
