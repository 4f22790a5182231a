"""A run with real branches, built with the evaluation's own row writers on synthetic picks: 1,200
picks of 300 scenes with 300 failures, a baseline, a model that is clearly better, one that is
clearly worse (the baseline's score negated) and one indistinguishable from the baseline (its score
with a little noise), and slices where a model is significantly worse and ones too small for an AUC.
"""

from __future__ import annotations

from dataclasses import asdict
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from pickeval.evaluate.rows import MetricRow, Picks, breakdown_rows, model_rows, pair_rows, slice_rows
from pickeval.metrics.breakdown import DEFAULT_ACCEPTANCE_GRID
from pickeval.reports import RunRows, report_from_rows
from pickeval.reports.cards import ModelCard
from pickeval.reports.scores import RunScores
from pickeval.schemas.outcomes import Outcome
from pickeval.schemas.results import ALL_CELLS, EVALUATIONS

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from pickeval.reports import Report, Table

__all__ = [
    "BASELINE",
    "BETTER",
    "SAME",
    "WORSE",
    "synthetic_regions",
    "synthetic_report",
    "synthetic_run",
    "synthetic_table",
    "table_titled",
]

BASELINE, BETTER, WORSE, SAME = "base", "better", "worse", "same"
N_PICKS, N_SCENES = 1200, 300


def synthetic_regions() -> NDArray[np.str_]:
    """The run's slice column (``semantic_class``) per pick: "hard" is where the better model is worse
    than the baseline; "tiny-*" are too small for an AUC."""
    index = np.arange(N_PICKS)
    region = np.full(N_PICKS, "easy", dtype="<U8")
    region[index % 10 == 0] = "tiny-a"
    region[index % 10 == 1] = "tiny-b"
    region[index % 10 == 9] = "hard"
    return region


def _build(n_replicates: int) -> tuple[pa.Table, list[ModelCard], RunScores]:
    rng = np.random.default_rng(7)
    index = np.arange(N_PICKS)
    region = synthetic_regions()
    hard = region == "hard"
    signal = rng.normal(size=N_PICKS)
    labels = signal + rng.normal(scale=0.6, size=N_PICKS) > np.quantile(signal, 0.25)
    tiny = (region == "tiny-a") | (region == "tiny-b")
    labels[tiny & (index % 80 != 0)] = True  # tiny slices: fewer failures than an AUC needs
    # failures spread over the codes, the expensive ones common enough for an interval
    codes = np.array([Outcome.MULTIPICK, Outcome.MISPICK, Outcome.AMNESTY, Outcome.DROP_IN_TOTE])
    outcomes = np.where(labels, int(Outcome.SUCCESS), rng.choice(codes, size=N_PICKS)).astype(np.int64)
    scenes = np.array([f"scene-{k // 4:04d}" for k in range(N_PICKS)])
    picks = Picks([f"pick-{k:05d}" for k in range(N_PICKS)], labels, outcomes, scenes)
    base = signal + rng.normal(scale=1.2, size=N_PICKS)
    better = signal + rng.normal(scale=0.2, size=N_PICKS)
    scores = {
        BASELINE: base,
        # in the hard slice the model's score says nothing: there it is worse than the baseline
        BETTER: 1.0 / (1.0 + np.exp(-2.0 * np.where(hard, rng.normal(size=N_PICKS), better))),
        WORSE: -base,
        SAME: base + rng.normal(scale=0.05, size=N_PICKS),
    }
    probability = {BETTER: True}
    grid = np.unique(np.round(np.array([*DEFAULT_ACCEPTANCE_GRID, 0.8]), 10))
    common: dict[str, Any] = {"n_replicates": n_replicates, "seed": 0, "confidence": 0.95}
    rows: list[MetricRow] = []
    first = None
    for mid, s in scores.items():
        rows += model_rows(
            mid, s, picks, probability=probability.get(mid, False), acceptance=0.8, max_fpr=0.1, **common
        )
        if mid != BASELINE:
            pair, breakdown = pair_rows(mid, s, base, picks, acceptance_grid=grid, **common)
            rows += pair
            first = first or breakdown
        rows += slice_rows(
            mid,
            "semantic_class",
            region,
            s,
            None if mid == BASELINE else base,
            picks,
            min_positives=10,
            min_negatives=10,
            confidence=0.95,
        )
    assert first is not None
    rows += breakdown_rows(BASELINE, first, picks.counts, side="baseline")
    created = datetime(2026, 3, 2, tzinfo=UTC)
    names = {BASELINE: "picker", BETTER: "shallow", WORSE: "negated picker", SAME: "picker twin"}
    records = [
        {
            **asdict(r),
            "run_id": "synthetic",
            "created_at": created,
            "model_name": names[r.model_id],
            "baseline_id": BASELINE,
            "split": "blocks",
            "role": "test",
            "cell_id": ALL_CELLS,
            "date": "2026-03-02",
        }
        for r in rows
    ]
    table = pa.Table.from_pylist(records, schema=EVALUATIONS)
    cards = [ModelCard(mid, name, "synthetic") for mid, name in names.items()]
    return table, cards, RunScores(picks.labels, picks.outcomes, scores)


def synthetic_table(*, n_replicates: int = 60) -> pa.Table:
    """The stored rows of the synthetic run, as the ``evaluations`` table holds them."""
    return _build(n_replicates)[0]


def synthetic_run(*, n_replicates: int = 60) -> tuple[RunRows, list[ModelCard], RunScores]:
    table, cards, scores = _build(n_replicates)
    return RunRows(table), cards, scores


def synthetic_report(run: tuple[RunRows, list[ModelCard], RunScores]) -> Report:
    """The report of ``run`` (`synthetic_run`), built from its rows as `pickeval report` builds one."""
    rows, cards, scores = run
    return report_from_rows(rows, cards, scores=scores)


def table_titled(report: Report, title: str) -> Table:
    """The first table of ``report`` whose title starts with ``title``."""
    return next(t for s in report.sections for t in s.tables if t.title.startswith(title))
