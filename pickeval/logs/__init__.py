"""Reading logs of any recorder: ROS 1 bags, ROS 2 bags (sqlite3 or MCAP storage), plain MCAP files.

`open_log` opens one log (a file or a bag directory) as a `LogSource`: its topics and counts, the
losses met while reading (truncation, damaged chunks, lying metadata, each with its byte offset),
and its messages decoded in log-time order. `search_logs` finds the logs under folders and says which
paths it passed over. `inspect_log` / `export_log` back ``pickeval inspect`` and ``pickeval export``.
"""

from __future__ import annotations

from pickeval.errors import LogReadError
from pickeval.logs.export import LogExport, export_log, export_paths
from pickeval.logs.formats import LogSearch, find_logs, search_logs
from pickeval.logs.inspect import LogReport, inspect_log, inspect_logs
from pickeval.logs.raw import ReadLoss
from pickeval.logs.reader import open_log
from pickeval.logs.source import LogMessage, LogSource, UnreadableLogError

__all__ = [
    "LogExport",
    "LogMessage",
    "LogReadError",
    "LogReport",
    "LogSearch",
    "LogSource",
    "ReadLoss",
    "UnreadableLogError",
    "export_log",
    "export_paths",
    "find_logs",
    "inspect_log",
    "inspect_logs",
    "open_log",
    "search_logs",
]
