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

`evaluate_predictions` is the same evaluation from scores already computed (stored predictions, or
a worker's): `evaluate_models` loads, predicts and calls it. Both refuse a model that learned from an
evaluated pick (`pickeval.evaluate.overlap`), unless the overlap is allowed and then said.

Every read of a run goes through one lake snapshot (`pickeval.evaluate.pinned`): the version it
read before writing anything is stored with its rows (``lake_version``), and a lake opened ``as_of``
that version (``pickeval evaluate --as-of``) reads the same picks, splits, features and predictions
again, so the numbers come back the same after new logs arrived. The rows are committed to the latest
lake whatever the version read.

A run's id is a hash of everything it depends on (models, picks, scores, options), so running the
same evaluation again finds its rows stored and writes nothing. Its settings (bootstrap seed,
replicates, confidence, operating acceptance) are stored as ``setting.*`` rows beside its numbers, and
each model's bootstrap draws come from a seed derived from the run's seed and its own id: the same
picks, scores and settings give the same intervals in every run, whichever models share it.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.engine import NULL_PROGRESS
from pickeval.errors import ConfigError, ModelError
from pickeval.evaluate.overlap import check_overlap, overlap_warnings
from pickeval.evaluate.pinned import latest, picks_unchanged, pinned
from pickeval.evaluate.result import DEFAULT_OPERATING_ACCEPTANCE, EvaluationOptions, EvaluationRun
from pickeval.evaluate.rows import (
    MetricRow,
    Picks,
    bootstrap_seed,
    breakdown_rows,
    coverage_rows,
    model_rows,
    overlap_rows,
    pair_rows,
    setting_rows,
    slice_rows,
)
from pickeval.evaluate.slicing import slice_labels
from pickeval.lake import Lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.metrics.breakdown import FailureBreakdown, failure_breakdown
from pickeval.models.contract import labels_of
from pickeval.models.predict import load_model, score_problem, scores_of, store_scores
from pickeval.models.training_picks import TrainingPicks, training_picks_of
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import NDArray

    from pickeval.engine import Progress
    from pickeval.models.contract import Model, ModelInfo
    from pickeval.models.predict import ModelRef

__all__ = [
    "DEFAULT_OPERATING_ACCEPTANCE",
    "EvaluationOptions",
    "EvaluationRun",
    "ModelScores",
    "evaluate_models",
    "evaluate_predictions",
    "read_run",
    "refuse_same_model_twice",
    "stored_scores",
]

ROWS_VERSION = 4
"""Which rows a run stores (2: curves with bands; 3: DeLong's variances, for the power of a
comparison; 4: settings and training overlap rows, a bootstrap stream per model); part of the run id,
so a lake evaluated by an older pickeval gets the new rows on the next run instead of finding the old
run stored."""


@dataclass(frozen=True)
class ModelScores:
    """One model's scores of picks, as `evaluate_predictions` takes them: its identity, pick id ->
    score (stored predictions, or computed by a worker) and the picks it learned from."""

    info: ModelInfo
    scores: Mapping[str, float]
    training_picks: TrainingPicks = field(default_factory=TrainingPicks.unknown)


def _resolve_split(split: str | None, models: Sequence[ModelInfo]) -> str | None:
    if split is not None:
        return split
    trained = {m.split for m in models if m.split is not None}
    if len(trained) > 1:
        msg = f"the models were trained on different splits ({', '.join(sorted(trained))}); pass --split"
        raise ConfigError(msg)
    return trained.pop() if trained else None


def _members(lake: Lake, split: str | None, role: str) -> list[str]:
    rows = lake.table("picks", columns=["pick_id"]) if split is None else read_split(lake, split, role=role)
    return [str(p) for p in rows.column("pick_id").to_pylist()]


def _digest(payload: object) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()


def _label(ref: ModelRef | Model, model: Model) -> str:
    return str(ref) if isinstance(ref, str | Path) else model.info.name


def refuse_same_model_twice(models: Sequence[tuple[str, str]]) -> None:
    """`ConfigError` when two of ``models`` ((label, model id)) are one model: a name given twice, or
    two copies of one checkpoint. Refused rather than merged, because a run stores its numbers by
    model id: two names of one model would be one set of rows under whichever name came first."""
    seen: dict[str, str] = {}
    for label, model_id in models:
        if model_id in seen:
            first = f"{seen[model_id]} and {label}" if seen[model_id] != label else f"{label} twice"
            msg = f"--models {first}: the same model (content hash {model_id[:12]}); name each model once"
            raise ConfigError(msg)
        seen[model_id] = label


def evaluate_models(
    lake: Lake | Path | str,
    models: Sequence[ModelRef | Model],
    *,
    baseline: ModelRef | Model = "picker",
    split: str | None = None,
    role: str = "test",
    options: EvaluationOptions | None = None,
    allow_overlap: bool = False,
    store: bool = True,
    progress: Progress | None = None,
) -> EvaluationRun:
    """Evaluate ``models`` beside ``baseline`` on the ``role`` picks of ``split`` (default: the split the
    checkpoints were trained on; all picks when only built-ins are named and no split is given): load
    them, score the picks they have no stored prediction for, and `evaluate_predictions`.
    `TrainTestOverlapError` when a model learned from an evaluated pick, unless ``allow_overlap``.
    ``progress`` hears each model scored, then the metrics."""
    lake = pinned(lake if isinstance(lake, Lake) else Lake(lake))
    base = load_model(baseline)
    named = [load_model(m) for m in models]
    refuse_same_model_twice([(_label(ref, m), m.info.model_id) for ref, m in zip(models, named, strict=True)])
    loaded = [base] + [m for m in named if m.info.model_id != base.info.model_id]
    split = _resolve_split(split, [m.info for m in loaded])
    members = _members(lake, split, role if split is not None else "all")
    # Refused before any scoring: a model trained on these picks is not scored on them.
    check_overlap(
        [(m.info, training_picks_of(m)) for m in loaded],
        members,
        role=role if split is not None else "all",
        allow_overlap=allow_overlap,
    )
    bar = progress if progress is not None else NULL_PROGRESS
    bar.start(len(loaded) + 1, f"evaluate {len(loaded)} models on {len(members)} picks")
    scored = []
    for model in loaded:
        # Stored with the run's rows (`evaluate_predictions`), in one hold of the lock.
        scored.append(stored_scores(lake, model, members, store=False))
        bar.advance(1, f"scored {model.info.name}")
    run = evaluate_predictions(
        lake,
        scored[1:],
        baseline=scored[0],
        split=split,
        role=role,
        members=members,
        options=options,
        allow_overlap=allow_overlap,
        store=store,
    )
    bar.advance(1, "metrics")
    bar.finish()
    return run


def stored_scores(
    lake: Lake, model: ModelRef | Model, pick_ids: Sequence[str], *, store: bool = True
) -> ModelScores:
    """The scores of ``model`` for ``pick_ids``: those the ``predictions`` table holds, and the others
    scored by the model, all read at one snapshot of ``lake`` (`pinned`). With ``store``, the scores
    computed here are written to the latest lake (not when its picks changed since the snapshot)."""
    loaded = load_model(model)
    read = pinned(lake)
    scores = scores_of(read, loaded.info.model_id, pick_ids)
    todo = [p for p in pick_ids if p not in scores]
    if not todo:
        return ModelScores(loaded.info, scores, training_picks_of(loaded))
    ids, values = loaded.predict(read, todo)
    problem = score_problem(loaded.info, todo, ids, values)
    if problem:
        where = f"checkpoint {model}: " if isinstance(model, str | Path) and Path(model).is_dir() else ""
        raise ModelError(where + problem)
    computed = dict(zip(ids, np.asarray(values, np.float64).tolist(), strict=True))
    scores.update(computed)
    if store and computed:
        write = latest(lake)
        with write.lock("pickeval evaluate"):
            if picks_unchanged(read, write):
                store_scores(write, loaded.info, computed)
    return ModelScores(loaded.info, scores, training_picks_of(loaded))


def evaluate_predictions(
    lake: Lake | Path | str,
    models: Sequence[ModelScores],
    *,
    baseline: ModelScores,
    split: str | None,
    role: str = "test",
    members: Sequence[str] | None = None,
    options: EvaluationOptions | None = None,
    allow_overlap: bool = False,
    store: bool = True,
) -> EvaluationRun:
    """Evaluate scores already computed (``models`` beside ``baseline``) on the ``role`` picks of
    ``split`` (``members``: those picks, when the caller has read them; all picks for no split). With
    ``store``, scores the ``predictions`` table lacks are written, then the run's rows. Every model is
    evaluated on the picks all of them scored. Every read is of one snapshot of ``lake`` (`pinned`;
    ``lake``'s own when opened ``as_of``), recorded in the rows; they are committed to the latest lake."""
    given = lake if isinstance(lake, Lake) else Lake(lake)
    lake = pinned(given)
    options = options or EvaluationOptions()
    role = role if split is not None else "all"
    refuse_same_model_twice([(m.info.name, m.info.model_id) for m in models])
    everyone = [baseline] + [m for m in models if m.info.model_id != baseline.info.model_id]
    picks_asked = list(members) if members is not None else _members(lake, split, role)
    if not picks_asked:
        where = (
            f"split {split!r}: its {role} role holds no picks"
            if split is not None
            else "the lake holds no picks"
        )
        msg = (
            f"{where}, so there is nothing to evaluate; pass a split whose {role} role holds picks (--split)"
        )
        raise ConfigError(msg)
    warnings = []
    if role != "test" and split is not None:
        warnings.append(f"evaluated on the {role!r} role: the test role is the honest one for a claim")
    common = [p for p in picks_asked if all(p in m.scores for m in everyone)]
    for model in everyone:
        missing = sum(p not in model.scores for p in picks_asked)
        if missing:
            warnings.append(
                f"{model.info.name} has no score for {missing} of {len(picks_asked)} picks; left out"
            )
    overlaps = check_overlap(
        [(m.info, m.training_picks) for m in everyone], common, role=role, allow_overlap=allow_overlap
    )
    warnings = overlap_warnings(overlaps) + warnings
    labels, outcomes, scenes = labels_of(lake, common)
    if labels.size < 4 or labels.all() or not labels.any():
        msg = (
            f"{len(common)} picks scored by every model ({int(labels.sum())} successes): an evaluation needs "
            "successes and failures; check the split's role and that `pickeval features` ran"
        )
        raise ModelError(msg)
    picks = Picks(common, labels, outcomes, np.array(scenes, dtype=str))
    arrays = {m.info.model_id: np.array([m.scores[p] for p in common], np.float64) for m in everyone}
    base_id = baseline.info.model_id
    base_scores = arrays[base_id]
    if options.baseline_threshold is not None:
        acceptance = float(np.mean(base_scores >= options.baseline_threshold))
    else:
        acceptance = options.acceptance if options.acceptance is not None else DEFAULT_OPERATING_ACCEPTANCE
    run_id = _digest(
        {
            "rows_version": ROWS_VERSION,
            "models": [m.info.model_id for m in everyone],
            "split": split,
            "role": role,
            "options": asdict(options),
            "scores": {mid: _digest(a.round(12).tolist()) for mid, a in arrays.items()},
            "picks": _digest(common),
        }
    )[:16]
    rows, breakdowns = _rows(lake, everyone, arrays, picks, acceptance=acceptance, options=options)
    stored_rows = [
        *rows,
        *setting_rows(base_id, _settings(options, acceptance, allow_overlap), picks.counts),
        *(
            r
            for m in everyone
            for r in coverage_rows(
                m.info.model_id,
                scored=sum(p in m.scores for p in picks_asked),
                asked=len(picks_asked),
                at=picks.counts,
            )
        ),
        *(
            r
            for o in overlaps
            for r in overlap_rows(
                o.model_id,
                fitted=o.n_fitted if o.known else None,
                early_stopping=o.n_early_stopping if o.known else None,
                at=picks.counts,
            )
        ),
    ]
    run = EvaluationRun(
        run_id=run_id,
        created_at=datetime.now(UTC).replace(microsecond=0),
        split=split or "",
        role=role,
        baseline=baseline.info,
        models=tuple(m.info for m in everyone),
        acceptance=acceptance,
        rows=tuple(stored_rows),
        breakdowns=breakdowns,
        warnings=tuple(warnings),
        overlaps=tuple(o for o in overlaps if o.n_seen or not o.known),
        options=options,
        n=picks.counts.n,
        n_success=picks.counts.n_success,
        n_failure=picks.counts.n_failure,
        lake_version=lake.version,
    )
    if not store:
        return run
    write = latest(given)
    with write.lock("pickeval evaluate"):
        if picks_unchanged(lake, write):
            for model in everyone:
                store_scores(
                    write, model.info, {p: model.scores[p] for p in picks_asked if p in model.scores}
                )
        if read_result(write, "evaluations", filter=pc.field("run_id") == run_id).num_rows:
            return run
        write_partitioned(write, "evaluations", run.table(), prefix=f"eval-{run_id}", key="metric")
    return EvaluationRun(**{**run.__dict__, "stored": True})


def _settings(options: EvaluationOptions, acceptance: float, allow_overlap: bool) -> dict[str, float]:
    """The numeric settings every number of a run depends on, stored as ``setting.*`` rows."""
    return {
        "seed": float(options.seed),
        "n_replicates": float(options.n_replicates),
        "confidence": options.confidence,
        "acceptance": acceptance,
        "max_fpr": options.max_fpr,
        "min_positives": float(options.min_positives),
        "min_negatives": float(options.min_negatives),
        "allow_overlap": float(allow_overlap),
    }


def _rows(
    lake: Lake,
    everyone: Sequence[ModelScores],
    arrays: dict[str, NDArray[np.float64]],
    picks: Picks,
    *,
    acceptance: float,
    options: EvaluationOptions,
) -> tuple[list[MetricRow], dict[str, FailureBreakdown]]:
    """The metric rows and the failure breakdown of each model against the baseline. Each model's
    bootstrap draws come from a seed derived from the run's seed and its own id (and the baseline's,
    for paired numbers): the same picks, scores and settings give the same numbers whichever other
    models share the run."""
    base_id = everyone[0].info.model_id
    base_scores = arrays[base_id]
    grid = np.unique(np.round(np.array([*options.acceptance_grid, acceptance]), 10))
    rows: list[MetricRow] = []
    breakdowns: dict[str, FailureBreakdown] = {}
    labels_by_slice = slice_labels(lake, picks.pick_ids, options.slices)
    for model in everyone:
        mid = model.info.model_id
        rows += model_rows(
            mid,
            arrays[mid],
            picks,
            probability=model.info.score_kind == "probability",
            acceptance=acceptance,
            max_fpr=options.max_fpr,
            n_replicates=options.n_replicates,
            seed=bootstrap_seed(options.seed, mid),
            confidence=options.confidence,
        )
        is_base = mid == base_id
        if not is_base:
            pair, breakdowns[mid] = pair_rows(
                mid,
                arrays[mid],
                base_scores,
                picks,
                acceptance_grid=grid,
                n_replicates=options.n_replicates,
                seed=bootstrap_seed(options.seed, mid, base_id),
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
        # The baseline's own rates from its own stream, not from the first model's pairing.
        own = failure_breakdown(
            picks.outcomes,
            base_scores,
            base_scores,
            groups=picks.scenes,
            acceptance=grid,
            n_replicates=options.n_replicates,
            seed=bootstrap_seed(options.seed, base_id),
            confidence=options.confidence,
        )
        rows += breakdown_rows(base_id, own, picks.counts, side="baseline")
    return rows, breakdowns


def read_run(lake: Lake | Path | str, run_id: str) -> pa.Table:
    """The stored rows of run ``run_id``."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    rows = read_result(store, "evaluations", filter=pc.field("run_id") == run_id)
    if rows.num_rows == 0:
        msg = f"{store.path}: no evaluation run {run_id!r}"
        raise ConfigError(msg)
    return rows
