"""Comparison reports: the stored evaluation rows of a run (and the lake's data summary) as one
self-contained HTML page, as Markdown, and as PNG figures.

>>> report = build_report(lake, ["ckpt/shallow", "oracle"], baseline="picker")
>>> write_report(report, Path("report.html"))

The report layer reads the ``evaluations`` table and checkpoint metadata; it never loads weights or
recomputes a metric (the evaluation layer stores every number it prints, curves included).
"""

from __future__ import annotations

from pickeval.reports.build import build_report, find_run, report_from_rows
from pickeval.reports.content import Figure, Report, Section, Table
from pickeval.reports.stored import RunRows
from pickeval.reports.write import FORMATS, write_report

__all__ = [
    "FORMATS",
    "Figure",
    "Report",
    "RunRows",
    "Section",
    "Table",
    "build_report",
    "find_run",
    "report_from_rows",
    "write_report",
]
