"""Evaluation runs: every model on the same picks, every metric, stored in the ``evaluations`` table.

`evaluate_models` scores the picks of one role of a split with each model (writing predictions where
they are missing), keeps the picks every model could score, and computes for each model the AUC with
DeLong and scene-bootstrap intervals, average precision, Brier score, log loss and ECE (probability
models), operating points (at the baseline's acceptance rate, at a fixed false-positive rate, at
Youden's J) with their confusion matrices, DeLong's paired test and the paired bootstrap against the
baseline, the failure breakdown against the baseline on an acceptance grid, and AUC per slice.

The baseline's acceptance rate: the lake logs executed picks only, so the engineered picker accepted
every one of them and its acceptance on the log is 100 %, where no model can differ. The operating
rate is therefore a setting: ``acceptance`` (a share), or ``baseline_threshold`` (the score the cell
runs the picker at; the rate is the share of picks scoring at or above it); by default 0.8.

A run's id is a hash of everything it depends on (models, picks, scores, options), so running the
same evaluation again finds its rows stored and writes nothing.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError, ModelError
from pickeval.evaluate.rows import MetricRow, Picks, breakdown_rows, model_rows, pair_rows, slice_rows
from pickeval.evaluate.slicing import DEFAULT_SLICES, slice_labels
from pickeval.lake import Lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.metrics.breakdown import DEFAULT_ACCEPTANCE_GRID, FailureBreakdown
from pickeval.schemas.results import ALL_CELLS, EVALUATIONS
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.models.contract import Model, ModelInfo
    from pickeval.models.predict import ModelRef

__all__ = [
    "DEFAULT_OPERATING_ACCEPTANCE",
    "EvaluationOptions",
    "EvaluationRun",
    "evaluate_models",
    "read_run",
]

DEFAULT_OPERATING_ACCEPTANCE = 0.8
ROWS_VERSION = 3
"""Which rows a run stores (2: curves with bands; 3: DeLong's variances, for the power of a
comparison); part of the run id, so a lake evaluated by an older
pickeval gets the new rows on the next run instead of finding the old run stored."""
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
            msg = "EvaluationOptions: give acceptance or baseline_threshold, not both"
            raise ConfigError(msg)
        if any(not 0.0 <= a <= 1.0 for a in self.acceptance_grid):
            msg = f"EvaluationOptions.acceptance_grid: rates must lie in [0, 1], got {self.acceptance_grid}"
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
    stored: bool = False  # False when the same run was stored before (nothing written)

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
            "baseline": self.baseline.model_id,
            "models": [asdict(m) for m in self.models],
            "n": self.n,
            "n_success": self.n_success,
            "n_failure": self.n_failure,
            "acceptance": self.acceptance,
            "warnings": list(self.warnings),
            "rows": [asdict(r) for r in self.rows],
        }


def _resolve_split(split: str | None, models: Sequence[Model]) -> str | None:
    if split is not None:
        return split
    trained = {m.info.split for m in models if m.info.split is not None}
    if len(trained) > 1:
        msg = f"the models were trained on different splits ({', '.join(sorted(trained))}); pass --split"
        raise ConfigError(msg)
    return trained.pop() if trained else None


def _members(lake: Lake, split: str | None, role: str) -> list[str]:
    from pickeval.splits import read_split

    rows = lake.table("picks", columns=["pick_id"]) if split is None else read_split(lake, split, role=role)
    return [str(p) for p in rows.column("pick_id").to_pylist()]


def _digest(payload: object) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def evaluate_models(
    lake: Lake | Path | str,
    models: Sequence[ModelRef | Model],
    *,
    baseline: ModelRef | Model = "picker",
    split: str | None = None,
    role: str = "test",
    options: EvaluationOptions | None = None,
    store: bool = True,
) -> EvaluationRun:
    """Evaluate ``models`` beside ``baseline`` on the ``role`` picks of ``split`` (default: the split the
    checkpoints were trained on; all picks when only built-ins are named and no split is given)."""
    from pickeval.models.contract import labels_of
    from pickeval.models.predict import load_model, predict, scores_of

    lake = lake if isinstance(lake, Lake) else Lake(lake)
    options = options or EvaluationOptions()
    base = load_model(baseline)
    loaded = [base] + [m for m in map(load_model, models) if m.info.model_id != base.info.model_id]
    split = _resolve_split(split, loaded)
    warnings = [
        f"{m.info.name} was trained on split {m.info.split!r}, evaluated on {split!r}: its training "
        "picks may be among the evaluated ones"
        for m in loaded
        if m.info.split is not None and m.info.split != split
    ]
    if role != "test" and split is not None:
        warnings.append(f"evaluated on the {role!r} role: the test role is the honest one for a claim")
    members = _members(lake, split, role if split is not None else "all")
    scores: dict[str, dict[str, float]] = {}
    for model in loaded:
        predict(lake, model, split=split, role=role if split is not None else None)
        scores[model.info.model_id] = scores_of(lake, model.info.model_id, members)
    common = [p for p in members if all(p in s for s in scores.values())]
    for model in loaded:
        missing = len(members) - len(scores[model.info.model_id])
        if missing:
            warnings.append(f"{model.info.name} has no score for {missing} of {len(members)} picks; left out")
    labels, outcomes, scenes = labels_of(lake, common)
    if labels.size < 4 or labels.all() or not labels.any():
        msg = (
            f"{len(common)} picks scored by every model ({int(labels.sum())} successes): an evaluation needs "
            "successes and failures; check the split's role and that `pickeval features` ran"
        )
        raise ModelError(msg)
    picks = Picks(common, labels, outcomes, np.array(scenes, dtype=str))
    arrays = {mid: np.array([s[p] for p in common], np.float64) for mid, s in scores.items()}
    base_scores = arrays[base.info.model_id]
    if options.baseline_threshold is not None:
        acceptance = float(np.mean(base_scores >= options.baseline_threshold))
    else:
        acceptance = options.acceptance if options.acceptance is not None else DEFAULT_OPERATING_ACCEPTANCE
    grid = np.unique(np.round(np.array([*options.acceptance_grid, acceptance]), 10))
    run_id = _digest(
        {
            "rows_version": ROWS_VERSION,
            "models": [m.info.model_id for m in loaded],
            "split": split,
            "role": role,
            "options": asdict(options),
            "scores": {mid: _digest(a.round(12).tolist()) for mid, a in arrays.items()},
            "picks": _digest(common),
        }
    )[:16]
    rows: list[MetricRow] = []
    breakdowns: dict[str, FailureBreakdown] = {}
    labels_by_slice = slice_labels(lake, common, options.slices)
    for model in loaded:
        mid = model.info.model_id
        rows += model_rows(
            mid,
            arrays[mid],
            picks,
            probability=model.info.score_kind == "probability",
            acceptance=acceptance,
            max_fpr=options.max_fpr,
            n_replicates=options.n_replicates,
            seed=options.seed,
            confidence=options.confidence,
        )
        is_base = mid == base.info.model_id
        if not is_base:
            pair, breakdowns[mid] = pair_rows(
                mid,
                arrays[mid],
                base_scores,
                picks,
                acceptance_grid=grid,
                n_replicates=options.n_replicates,
                seed=options.seed,
                confidence=options.confidence,
            )
            rows += pair
        for column, values in labels_by_slice.items():
            rows += slice_rows(
                mid,
                column,
                values,
                arrays[mid],
                None if is_base else base_scores,
                picks,
                min_positives=options.min_positives,
                min_negatives=options.min_negatives,
                confidence=options.confidence,
            )
    if breakdowns:
        first = next(iter(breakdowns.values()))
        rows += breakdown_rows(base.info.model_id, first, picks.counts, side="baseline")
    run = EvaluationRun(
        run_id=run_id,
        created_at=datetime.now(UTC).replace(microsecond=0),
        split=split or "",
        role=role if split is not None else "all",
        baseline=base.info,
        models=tuple(m.info for m in loaded),
        acceptance=acceptance,
        rows=tuple(rows),
        breakdowns=breakdowns,
        warnings=tuple(warnings),
        n=picks.counts.n,
        n_success=picks.counts.n_success,
        n_failure=picks.counts.n_failure,
    )
    if not store:
        return run
    with lake.lock("pickeval evaluate"):
        if read_result(lake, "evaluations", filter=pc.field("run_id") == run_id).num_rows:
            return run
        write_partitioned(lake, "evaluations", run.table(), prefix=f"eval-{run_id}", key="metric")
    return EvaluationRun(**{**run.__dict__, "stored": True})


def read_run(lake: Lake | Path | str, run_id: str) -> pa.Table:
    """The stored rows of run ``run_id``."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    rows = read_result(store, "evaluations", filter=pc.field("run_id") == run_id)
    if rows.num_rows == 0:
        msg = f"{store.path}: no evaluation run {run_id!r}"
        raise ConfigError(msg)
    return rows
