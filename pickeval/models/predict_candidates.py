"""``pickeval predict --candidates``: every logged candidate of a scene scored by one model.

What a model would choose as the picker depends on its scores of all the candidates of a scene, not of
the executed one alone. Each model kind scores them from what it scores picks from:

- ``picker``: the score the picker logged with each candidate (``candidates.score``);
- ``shallow``: the candidate's expert features (``candidate_features``, `pickeval features
  --candidates`), through the same input allow-list as for picks;
- ``oracle``: the synthetic cell's truth per candidate (``candidate_truth.p_success``), where the cell
  logged it;
- ``deep``: refused: it reads crops, and crops of candidates are not built.

Incremental like `pickeval.models.predict.predict`: candidates with a current row of the model are
skipped, rows of a scene re-ingested with other content are stale (never read, removed on the next
write of the model), and a candidate without inputs (no current feature row, no logged score) stays
unscored and is counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.errors import ModelError
from pickeval.features.candidates import CANDIDATE_FEATURES_SCHEMA, of_candidate_feature_set, scene_sources
from pickeval.features.registry import FEATURE_SET_VERSION
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.models.candidate_store import (
    TABLE,
    current_mask,
    read_candidate_predictions,
    remove_stale_candidate_predictions,
    write_candidate_scores,
)
from pickeval.models.contract import FeatureMatrix, check_inputs
from pickeval.models.predict import (
    PredictionReport,
    _checkpoint_named,
    check_role,
    load_model,
    score_problem,
)
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from numpy.typing import NDArray

    from pickeval.models.contract import Model
    from pickeval.models.predict import ModelRef

__all__ = ["CandidatePredictionReport", "candidate_feature_matrix", "predict_candidates"]

_KEY = ("scene_id", "candidate_index")


@dataclass(frozen=True)
class CandidatePredictionReport(PredictionReport):
    """A `PredictionReport` counting candidates: written, up to date, without inputs, re-scored."""

    def lines(self) -> list[str]:
        where = self.scope or "the lake"
        if self.written + self.up_to_date + self.unscored == 0:
            return [f"{self.name} ({self.model_id[:12]}): nothing to score: {where} holds no candidates"]
        line = (
            f"{self.name} ({self.model_id[:12]}): {self.written} candidate predictions written, "
            f"{self.up_to_date} up to date"
        )
        if self.rescored:
            line += f" ({self.rescored} re-scored: their scene was re-ingested with other content)"
        if self.unscored:
            line += f", {self.unscored} candidates without inputs"
        return [line]


def _keys(table: pa.Table) -> list[str]:
    """``scene_id#candidate_index`` of each row: one string per candidate, for set arithmetic."""
    return [f"{s}#{i}" for s, i in zip(*(table.column(c).to_pylist() for c in _KEY), strict=True)]


def candidate_feature_matrix(
    lake: Lake, candidates: pa.Table, *, names: Sequence[str], feature_set_version: int
) -> tuple[pa.Table, FeatureMatrix]:
    """The expert features ``names`` (allow-listed, as for picks) of those of ``candidates`` (rows
    with ``scene_id``, ``candidate_index``) that have a current ``candidate_features`` row of
    ``feature_set_version``: the candidates found, and their matrix (``pick_ids`` = their keys)."""
    columns = check_inputs("features", list(names))
    rows = lake.table(
        "candidate_features",
        columns=[*_KEY, "source_id", "feature_set_version", *columns],
        schema=CANDIDATE_FEATURES_SCHEMA,
        filter=pc.field("feature_set_version") == feature_set_version,
        files=of_candidate_feature_set(feature_set_version),
    )
    rows = rows.filter(pa.array(current_mask(rows, scene_sources(lake)), pa.bool_()))
    wanted = set(_keys(candidates))
    keys = _keys(rows)
    # One row per candidate, of those asked for: a candidate computed twice keeps its first row.
    seen: set[str] = set()
    keep = []
    for key in keys:
        keep.append(key in wanted and key not in seen)
        seen.add(key)
    rows = rows.filter(pa.array(keep, pa.bool_()))
    values = np.column_stack(
        [rows.column(c).to_numpy(zero_copy_only=False).astype(np.float32) for c in columns]
    ).reshape(rows.num_rows, len(columns))
    return rows.select(list(_KEY)), FeatureMatrix(_keys(rows), values, tuple(columns))


def _truth(lake: Lake) -> pa.Table:
    if not lake.files("candidate_truth"):
        msg = (
            f"{lake.path}: no candidate_truth table; the oracle scores candidates only in a lake of a "
            "synthetic cell that logs each candidate's truth: `pickeval simulate --candidate-truth` "
            "(config key candidate_truth), then `pickeval ingest`"
        )
        raise ModelError(msg)
    rows = lake.table("candidate_truth", columns=[*_KEY, "p_success"])
    return rows.filter(pc.is_valid(rows["p_success"]))


def _scores(lake: Lake, model: Model, todo: pa.Table) -> tuple[pa.Table, NDArray[np.float64]]:
    """The candidates of ``todo`` that ``model`` can score, and their scores."""
    kind = model.info.kind
    if kind == "picker":
        rows = todo.filter(pc.is_valid(todo["score"]))
        return rows.select(list(_KEY)), rows.column("score").to_numpy(zero_copy_only=False).astype(np.float64)
    if kind == "oracle":
        truth = _truth(lake)
        rows = todo.select(list(_KEY)).join(truth, list(_KEY), join_type="inner")
        values = rows.column("p_success").to_numpy(zero_copy_only=False).astype(np.float64)
        return rows.select(list(_KEY)), np.clip(values, 0.0, 1.0)
    if kind == "shallow":
        from pickeval.models.shallow import ShallowModel  # xgboost: imported when a shallow model scores

        assert isinstance(model, ShallowModel)
        version = model.meta.feature_set_version or FEATURE_SET_VERSION
        found, matrix = candidate_feature_matrix(
            lake, todo, names=model.config.features, feature_set_version=version
        )
        if found.num_rows == 0:
            msg = (
                f"{lake.path}: no current candidate_features rows of feature set v{version} for the "
                f"{todo.num_rows} candidates to score; run "
                f"`pickeval features --lake {lake.path} --candidates`"
            )
            raise ModelError(msg)
        return found, model._probabilities(matrix)
    if kind in ("deep", "fused"):
        msg = (
            f"{model.info.name} ({model.info.model_id[:12]}): a {kind} model reads crops, and crops of "
            "candidates are not built; score candidates with a shallow checkpoint, picker or oracle, "
            "and this model's executed picks with `pickeval predict` without --candidates"
        )
        raise ModelError(msg)
    msg = f"{model.info.name}: model kind {kind!r} cannot score candidates; use picker, oracle or shallow"
    raise ModelError(msg)


def predict_candidates(
    lake: Lake | Path | str,
    model: ModelRef | Model,
    *,
    split: str | None = None,
    role: str | None = None,
) -> CandidatePredictionReport:
    """Score every candidate of ``lake`` (or of the scenes of ``split``, one ``role`` of it) not yet
    scored by ``model`` into ``candidate_predictions``; see the module docstring."""
    check_role(split, role)
    store = lake if isinstance(lake, Lake) else Lake(lake)
    loaded = load_model(model)
    info = loaded.info
    scope = ""
    with store.lock("pickeval predict --candidates"):
        candidates = store.table("candidates", columns=[*_KEY, "score"])
        if split is not None:
            scenes = read_split(store, split, role=role).column("scene_id")
            candidates = candidates.filter(pc.is_in(candidates["scene_id"], scenes))
            scope = f"split {split!r}" + (f", role {role}" if role is not None else "")
        done = set(_keys(read_candidate_predictions(store, model_id=info.model_id)))
        keys = _keys(candidates)
        todo = candidates.filter(pa.array([k not in done for k in keys], pa.bool_()))
        if todo.num_rows == 0:
            return CandidatePredictionReport(info.model_id, info.name, 0, candidates.num_rows, 0, scope=scope)
        stored = read_result(store, TABLE, filter=pc.field("model_id") == info.model_id)
        stale = set(_keys(stored)) - done
        if stale:
            remove_stale_candidate_predictions(store, info.model_id)
        found, scores = _scores(store, loaded, todo)
        asked, ids = _keys(todo), _keys(found)
        problem = score_problem(info, asked, ids, scores)
        if problem:
            raise ModelError(_checkpoint_named(model, problem.replace("picks", "candidates")))
        written = write_candidate_scores(store, info, found, np.asarray(scores, np.float64))
    return CandidatePredictionReport(
        info.model_id,
        info.name,
        written,
        candidates.num_rows - todo.num_rows,
        todo.num_rows - written,
        rescored=len(stale & set(ids)),
        scope=scope,
    )
