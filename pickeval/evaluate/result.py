"""What an evaluation run is: its options (`EvaluationOptions`) and its result (`EvaluationRun`: the
rows as stored, plus the objects the summary reads). `pickeval.evaluate.run` computes them."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Annotated, Any

import pyarrow as pa

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError
from pickeval.evaluate.slicing import DEFAULT_SLICES
from pickeval.metrics.breakdown import DEFAULT_ACCEPTANCE_GRID
from pickeval.schemas.results import ALL_CELLS, EVALUATIONS
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from datetime import datetime

    from pickeval.evaluate.overlap import Overlap
    from pickeval.evaluate.rows import MetricRow
    from pickeval.metrics.breakdown import FailureBreakdown
    from pickeval.models.contract import ModelInfo

__all__ = ["DEFAULT_OPERATING_ACCEPTANCE", "EvaluationOptions", "EvaluationRun"]

DEFAULT_OPERATING_ACCEPTANCE = 0.8
Share = Annotated[float, Range(0, 1)]


@dataclass(frozen=True)
class EvaluationOptions:
    acceptance: Share | None = None  # the baseline's operating acceptance rate (default 0.8)
    baseline_threshold: float | None = None  # or the score the cell runs the baseline at
    max_fpr: Share = 0.1  # the fixed-FPR operating point
    n_replicates: Annotated[int, Range(1, 100_000)] = 1000
    seed: int = 0
    confidence: Annotated[float, Range(0, 1, min_open=True, max_open=True)] = 0.95
    slices: tuple[str, ...] = DEFAULT_SLICES
    min_positives: Annotated[int, Range(0, 1_000_000)] = 10  # a slice's AUC needs this many of each
    min_negatives: Annotated[int, Range(0, 1_000_000)] = 10
    acceptance_grid: tuple[float, ...] = DEFAULT_ACCEPTANCE_GRID

    def __post_init__(self) -> None:
        check_fields(self)
        if self.acceptance is not None and self.baseline_threshold is not None:
            msg = "give acceptance (--acceptance) or baseline_threshold (--baseline-threshold), not both"
            raise ConfigError(msg)
        if any(not 0.0 <= a <= 1.0 for a in self.acceptance_grid):
            msg = f"acceptance_grid: rates must lie in [0, 1], got {self.acceptance_grid}"
            raise ConfigError(msg)


@dataclass(frozen=True)
class EvaluationRun(Tabular):
    """The result of `evaluate_models`: rows as stored, plus the objects the summary reads."""

    run_id: str
    created_at: datetime
    split: str
    role: str
    baseline: ModelInfo
    models: tuple[ModelInfo, ...]
    n: int
    n_success: int
    n_failure: int
    acceptance: float  # the baseline's operating rate
    rows: tuple[MetricRow, ...]
    breakdowns: dict[str, FailureBreakdown] = field(repr=False)
    warnings: tuple[str, ...] = ()
    # Models that saw evaluated picks in training (allowed) or recorded no training picks.
    overlaps: tuple[Overlap, ...] = ()
    options: EvaluationOptions = field(default_factory=lambda: EvaluationOptions())
    stored: bool = False  # False when the same run was stored before (nothing written)
    # The lake snapshot (manifest version) every input of the run was read at; None: not recorded.
    lake_version: int | None = None

    def metric(
        self,
        model_id: str,
        metric: str,
        *,
        method: str | None = None,
        slice_column: str = "",
        slice_value: str = "",
    ) -> MetricRow:
        for row in self.rows:
            if (row.model_id, row.metric, row.slice_column, row.slice_value) == (
                model_id,
                metric,
                slice_column,
                slice_value,
            ) and (method is None or row.method == method):
                return row
        msg = f"run {self.run_id}: no metric {metric!r} for model {model_id} ({slice_column}={slice_value})"
        raise KeyError(msg)

    def summary_lines(self) -> list[str]:
        from pickeval.evaluate.console import summary_lines

        return summary_lines(self)

    def to_arrow(self) -> pa.Table:
        """Every metric row of the run, as the ``evaluations`` table holds them."""
        return self.table()

    def table(self) -> pa.Table:
        """The rows as the ``evaluations`` table holds them."""
        names = {m.model_id: m.name for m in self.models}
        records = [
            {
                **asdict(r),
                "run_id": self.run_id,
                "created_at": self.created_at,
                "model_name": names.get(r.model_id, r.model_id),
                "baseline_id": self.baseline.model_id,
                "split": self.split,
                "role": self.role,
                "lake_version": self.lake_version,
                "cell_id": ALL_CELLS,
                "date": self.created_at.date().isoformat(),
            }
            for r in self.rows
        ]
        return pa.Table.from_pylist(records, schema=EVALUATIONS)

    def to_json(self) -> dict[str, Any]:
        return {
            "run_id": self.run_id,
            "created_at": self.created_at.isoformat(),
            "split": self.split,
            "role": self.role,
            "lake_version": self.lake_version,
            "baseline": self.baseline.model_id,
            "models": [asdict(m) for m in self.models],
            "n": self.n,
            "n_success": self.n_success,
            "n_failure": self.n_failure,
            "acceptance": self.acceptance,
            "settings": asdict(self.options),
            "warnings": list(self.warnings),
            "overlap": [o.to_json() for o in self.overlaps],
            "rows": [asdict(r) for r in self.rows],
        }
