"""Writing a report: the HTML page or the Markdown file, and the figures as PNG files."""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from pickeval.errors import ConfigError
from pickeval.reports.errors import ReportError
from pickeval.reports.html import render_html
from pickeval.reports.markdown import render_markdown

if TYPE_CHECKING:
    from pickeval.reports.content import Report

__all__ = ["FORMATS", "ReportWriteError", "write_report"]

FORMATS = ("html", "md", "pdf")
_SUFFIXES = {".md": "md", ".markdown": "md", ".pdf": "pdf", ".html": "html", ".htm": "html"}
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
"""The browsers that print the PDF (headless), looked up on PATH in this order."""


class ReportWriteError(ReportError):
    """A report file cannot be written."""


def _atomic(path: Path, data: bytes, *, option: str = "--out") -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        tmp.replace(path)
    except OSError as err:
        msg = f"{path}: cannot be written ({err.strerror or err}); pass a writable {option}"
        raise ReportWriteError(msg) from err


def report_format(out: Path, fmt: str | None) -> str:
    """The format of ``out``: ``fmt`` when given (it must agree with a known suffix), else the suffix's
    (.md, .pdf; anything else is HTML)."""
    by_suffix = _SUFFIXES.get(out.suffix.lower())
    if fmt is None:
        return by_suffix or "html"
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: choose one of {', '.join(FORMATS)}"
        raise ConfigError(msg)
    if by_suffix is not None and by_suffix != fmt:
        msg = f"--out {out}: a {out.suffix} file cannot hold --format {fmt}; name it *.{fmt} or drop --format"
        raise ConfigError(msg)
    return fmt


def chromium() -> str | None:
    """The headless browser that prints PDFs, or None."""
    return next((found for name in CHROMIUM_NAMES if (found := shutil.which(name))), None)


def _pdf(html: str, out: Path) -> bytes:
    """The page printed to PDF by headless Chromium (the page is self-contained: nothing is fetched)."""
    browser = chromium()
    if browser is None:
        msg = f"--out {out}: a PDF is printed by Chromium, not on PATH; install chromium or write .html"
        raise ReportWriteError(msg)
    with tempfile.TemporaryDirectory(prefix="pickeval-pdf-") as folder:
        page, pdf = Path(folder) / "report.html", Path(folder) / "report.pdf"
        page.write_text(html, encoding="utf-8")
        args = [
            browser,
            "--headless",
            "--no-sandbox",  # reports may be written as root in a container, where the sandbox cannot start
            "--disable-gpu",
            "--no-first-run",
            f"--user-data-dir={Path(folder) / 'profile'}",
            "--no-pdf-header-footer",
            f"--print-to-pdf={pdf}",
            page.as_uri(),
        ]
        try:
            subprocess.run(args, check=False, capture_output=True, timeout=120)
        except (OSError, subprocess.TimeoutExpired) as err:
            msg = f"--out {out}: Chromium ({browser}) could not print the PDF ({err}); write .html instead"
            raise ReportWriteError(msg) from err
        data = pdf.read_bytes() if pdf.exists() else b""
    if not data.startswith(b"%PDF"):
        msg = f"--out {out}: Chromium ({browser}) printed no PDF; write .html instead"
        raise ReportWriteError(msg)
    return data


def write_report(
    report: Report, out: Path, *, fmt: str | None = None, figures: Path | None = None
) -> list[Path]:
    """Write ``report`` to ``out`` as ``fmt`` (default: by the suffix of ``out``: .md, .pdf, else
    HTML) and, with ``figures``, each figure as ``<name>.png`` there; returns the files written. A
    file appears whole or not at all."""
    fmt = report_format(out, fmt)
    written = []
    if figures is not None:
        for figure in report.figures:
            _atomic(figures / f"{figure.name}.png", figure.png(), option="--figures")
            written.append(figures / f"{figure.name}.png")
    if fmt == "html":
        data = render_html(report).encode()
    elif fmt == "pdf":
        data = _pdf(render_html(report), out)
    else:
        relative = None
        if figures is not None:
            relative = Path(os.path.relpath(figures.resolve(), out.resolve().parent)).as_posix()
        data = render_markdown(report, figures=relative).encode()
    _atomic(out, data)
    return [out, *written]
