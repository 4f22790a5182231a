"""Writing a report: the HTML page or the Markdown file, and the figures as PNG files."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from pickeval.errors import ConfigError
from pickeval.reports.errors import ReportError
from pickeval.reports.html import render_html
from pickeval.reports.markdown import render_markdown

if TYPE_CHECKING:
    from pickeval.reports.content import Report

__all__ = ["FORMATS", "ReportWriteError", "write_report"]

FORMATS = ("html", "md")


class ReportWriteError(ReportError):
    """A report file cannot be written."""


def _atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_bytes(data)
        tmp.replace(path)
    except OSError as err:
        msg = f"{path}: cannot be written ({err.strerror or err}); pass a writable --out"
        raise ReportWriteError(msg) from err


def write_report(report: Report, out: Path, *, fmt: str = "html", figures: Path | None = None) -> list[Path]:
    """Write ``report`` to ``out`` as ``fmt`` and, with ``figures``, each figure as ``<name>.png`` there;
    returns the files written. A file appears whole or not at all."""
    if fmt not in FORMATS:
        msg = f"--format {fmt!r}: choose one of {', '.join(FORMATS)}"
        raise ConfigError(msg)
    written = []
    if figures is not None:
        for figure in report.figures:
            _atomic(figures / f"{figure.name}.png", figure.png())
            written.append(figures / f"{figure.name}.png")
    if fmt == "html":
        text = render_html(report)
    else:
        relative = None
        if figures is not None:
            relative = Path(os.path.relpath(figures.resolve(), out.resolve().parent)).as_posix()
        text = render_markdown(report, figures=relative)
    _atomic(out, text.encode())
    return [out, *written]
