"""The stored rows of one evaluation run, indexed for the report (read, never recomputed)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import pyarrow.compute as pc

from pickeval.lake.results import read_result
from pickeval.reports.errors import ReportError

if TYPE_CHECKING:
    from datetime import datetime

    import pyarrow as pa

    from pickeval.lake import Lake

__all__ = ["RunRows", "Stored", "read_runs"]


@dataclass(frozen=True)
class Stored:
    metric: str
    value: float | None
    low: float | None
    high: float | None
    method: str
    slice_column: str
    slice_value: str
    n: int
    n_success: int
    n_failure: int


class RunRows:
    """Rows of one run of the ``evaluations`` table, by model, metric, method and slice."""

    def __init__(self, table: pa.Table) -> None:
        records: list[dict[str, Any]] = table.to_pylist()
        if not records:
            msg = "an evaluation run without rows"
            raise ReportError(msg)
        runs = {r["run_id"] for r in records}
        if len(runs) != 1:
            msg = f"rows of {len(runs)} runs given; pass the rows of one run"
            raise ReportError(msg)
        first = records[0]
        self.run_id: str = first["run_id"]
        self.created_at: datetime = first["created_at"]
        self.split: str = first["split"] or ""
        self.role: str = first["role"] or ""
        self.baseline_id: str = first["baseline_id"] or ""
        # The lake snapshot the run read; None in the rows of an older pickeval (or hand-made rows).
        version = first.get("lake_version")
        self.lake_version: int | None = None if version is None else int(version)
        self.names: dict[str, str] = {}
        self._rows: dict[tuple[str, str, str, str], list[Stored]] = {}
        for r in records:
            self.names.setdefault(r["model_id"], r["model_name"] or r["model_id"])
            stored = Stored(
                r["metric"],
                r["value"],
                r["low"],
                r["high"],
                r["method"] or "",
                r["slice_column"] or "",
                r["slice_value"] or "",
                int(r["n"] or 0),
                int(r["n_success"] or 0),
                int(r["n_failure"] or 0),
            )
            key = (r["model_id"], r["metric"], stored.slice_column, stored.slice_value)
            self._rows.setdefault(key, []).append(stored)

    @property
    def model_ids(self) -> list[str]:
        return list(self.names)

    def get(
        self,
        model_id: str,
        metric: str,
        *,
        method: str | None = None,
        slice_column: str = "",
        slice_value: str = "",
    ) -> Stored | None:
        for row in self._rows.get((model_id, metric, slice_column, slice_value), []):
            if method is None or row.method == method:
                return row
        return None

    def value(self, model_id: str, metric: str, **where: str) -> float | None:
        row = self.get(model_id, metric, **where)
        return None if row is None else row.value

    def series(self, model_id: str, metric: str, slice_column: str) -> list[Stored]:
        """Rows of ``metric`` over the values of ``slice_column`` (numeric values in order)."""
        rows = [
            row
            for (mid, m, column, _), found in self._rows.items()
            if mid == model_id and m == metric and column == slice_column
            for row in found
        ]
        return sorted(rows, key=lambda r: _order(r.slice_value))

    def slice_values(self, slice_column: str) -> list[str]:
        values = {v for (_, _, column, v) in self._rows if column == slice_column}
        return sorted(values, key=_order)

    def metrics(self, model_id: str, slice_column: str = "") -> set[str]:
        """The metrics stored for ``model_id`` on ``slice_column``."""
        return {m for (mid, m, column, _) in self._rows if mid == model_id and column == slice_column}

    def slice_columns(self) -> list[str]:
        return sorted({column for (_, _, column, _) in self._rows if column})


_FIRST_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _order(value: str) -> tuple[int, float, str]:
    """Numbers, and bins named by numbers (``[0.05, 0.2)``, ``>= 0.5``, ``12.5-40``), in numeric
    order by their first number; other labels after them, alphabetically."""
    try:
        return (0, float(value), value)
    except ValueError:
        pass
    found = _FIRST_NUMBER.search(value)
    if found is not None and not value[: found.start()].strip("[(>=<≥ "):
        return (0, float(found.group()), value)
    return (1, 0.0, value)


def read_runs(lake: Lake, run_ids: set[str]) -> dict[str, RunRows]:
    """The stored rows of each of ``run_ids`` found in the lake's ``evaluations`` table (one read)."""
    if not run_ids:
        return {}
    rows = read_result(lake, "evaluations", filter=pc.field("run_id").isin(sorted(run_ids)))
    found = {}
    for run_id in run_ids:
        part = rows.filter(pc.equal(rows["run_id"], run_id))
        if part.num_rows:
            found[run_id] = RunRows(part)
    return found
