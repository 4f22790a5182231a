"""The report in a real browser: headless Chromium loads the page, every figure decodes, nothing is
logged as an error, and the page can be captured and printed."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

from pickeval.reports import build_report, write_report
from tests.support.browser import chromium_path, open_page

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
    assert len(check.images) == len(report.figures) == 6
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
