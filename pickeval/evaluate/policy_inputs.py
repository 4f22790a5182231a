"""The logged bandit of a lake, as the off-policy estimators take it: ragged candidate sets per scene.

A scene is an arm set (its logged candidates, in ``candidate_index`` order); its executed pick is the
logged action, with the propensity the cell logged (``picks.propensity``) and the outcome as the
reward (success, or one failure code's indicator). Picks without a propensity (a log older than the
logging contract, a policy that tells none) are left out and counted, as are scenes whose executed
candidate is not among their logged candidates and a second pick of one scene (an arm set is chosen
from once). Totes group the bootstrap (consecutive scenes share a tote and its items); a log that
names no tote groups by scene, and says so.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.errors import PickevalError
from pickeval.models.candidate_store import read_candidate_predictions
from pickeval.schemas.outcomes import FAILURE_CODES

if TYPE_CHECKING:
    from collections.abc import Collection

    from numpy.typing import NDArray

    from pickeval.lake import Lake

__all__ = [
    "RATES",
    "LoggedPicks",
    "PolicyEvaluationError",
    "candidate_scores",
    "candidate_truth",
    "read_logged_picks",
]

RATES: tuple[str, ...] = ("success", *(code.code_name for code in FAILURE_CODES))
"""The rates estimated for every target: the success rate and each failure code's."""
TRUTH_TABLE = "candidate_truth"


class PolicyEvaluationError(PickevalError):
    """The lake's log cannot answer the question (no propensities, no support, nothing scored)."""


@dataclass(frozen=True)
class LoggedPicks:
    """The lake's logged bandit: ``offsets`` cut the flat candidate arrays into scenes."""

    scene_ids: NDArray[np.object_]  # per scene
    offsets: NDArray[np.int64]  # S + 1
    candidate_index: NDArray[np.int64]  # per candidate
    picker_score: NDArray[np.float64]  # per candidate: the engineered score the cell logged
    logged: NDArray[np.int64]  # per scene: the executed candidate's position within its scene
    propensity: NDArray[np.float64]  # per scene
    outcome_code: NDArray[np.object_]  # per scene
    groups: NDArray[np.object_]  # per scene: tote id (the scene id where the log names no tote)
    policies: tuple[str, ...]
    source_set: str  # sha256 prefix over the sorted committed source ids
    n_sources: int
    notes: tuple[str, ...]

    @property
    def n_scenes(self) -> int:
        return int(self.propensity.size)

    def reward(self, rate: str) -> NDArray[np.float64]:
        """Per scene: 1 where the outcome is ``rate`` (``success``: the label), 0 elsewhere."""
        return np.asarray(self.outcome_code == rate, dtype=np.float64)


def _source_set(lake: Lake) -> tuple[str, int]:
    ids = sorted(lake.committed_sources())
    return hashlib.sha256("\n".join(ids).encode()).hexdigest()[:16], len(ids)


def read_logged_picks(lake: Lake, *, pick_ids: Collection[str] | None = None) -> LoggedPicks:
    """The logged bandit of ``lake`` (of the picks ``pick_ids`` only, when given: a split's role);
    `PolicyEvaluationError` when no pick carries a propensity."""
    picks = lake.table(
        "picks",
        columns=[
            "pick_id",
            "scene_id",
            "candidate_index",
            "propensity",
            "policy",
            "outcome_code",
            "tote_id",
            "attempt_id",
        ],
    )
    if pick_ids is not None:
        picks = picks.filter(pc.is_in(picks["pick_id"], pa.array(sorted(pick_ids), pa.string())))
    n_picks = picks.num_rows
    picks = picks.filter(pc.is_valid(picks["propensity"]))
    notes = []
    if picks.num_rows < n_picks:
        notes.append(f"{n_picks - picks.num_rows} of {n_picks} picks carry no propensity and are left out")
    if picks.num_rows == 0:
        msg = (
            f"{lake.path}: no pick carries a propensity (picks.propensity is null in all {n_picks}); "
            "log an exploration policy (pickeval simulate --policy uniform, epsilon-greedy or softmax)"
        )
        raise PolicyEvaluationError(msg)
    picks = picks.sort_by([("scene_id", "ascending"), ("attempt_id", "ascending")])
    scene_of_pick = np.array(picks["scene_id"].to_pylist(), dtype=object)
    first = np.concatenate(([True], scene_of_pick[1:] != scene_of_pick[:-1]))
    if not first.all():
        notes.append(f"{int((~first).sum())} later picks of a scene already picked from are left out")
    picks = picks.filter(pa.array(first))
    candidates = lake.table("candidates", columns=["scene_id", "candidate_index", "score"])
    candidates = candidates.filter(pc.is_in(candidates["scene_id"], picks["scene_id"]))
    candidates = candidates.sort_by([("scene_id", "ascending"), ("candidate_index", "ascending")])
    cand_scene = np.array(candidates["scene_id"].to_pylist(), dtype=object)
    cand_index = candidates["candidate_index"].to_numpy(zero_copy_only=False).astype(np.int64)
    scene_ids, starts = np.unique(cand_scene, return_index=True)
    offsets = np.append(starts, cand_scene.size).astype(np.int64)
    # Each pick's executed candidate: its position within its scene's candidates.
    positions = pa.table(
        {
            "scene_id": candidates["scene_id"].cast(pa.string()),
            "candidate_index": candidates["candidate_index"].cast(pa.int64()),
            "position": pa.array(np.arange(candidates.num_rows), pa.int64()),
        }
    )
    keyed = picks.append_column("row", pa.array(np.arange(picks.num_rows), pa.int64()))
    keyed = keyed.set_column(
        keyed.schema.get_field_index("candidate_index"),
        "candidate_index",
        keyed["candidate_index"].cast(pa.int64()),
    )
    joined = keyed.select(["scene_id", "candidate_index", "row"]).join(
        positions, ["scene_id", "candidate_index"], join_type="inner"
    )
    flat = np.full(picks.num_rows, -1, np.int64)
    flat[joined["row"].to_numpy()] = joined["position"].to_numpy()
    found = flat >= 0
    if not found.all():
        notes.append(f"{int((~found).sum())} picks whose candidate the scene did not log are left out")
    # In scene order (the candidates' order), whatever order the two sorts gave.
    order = np.argsort(flat[found], kind="stable")
    picks = picks.filter(pa.array(found)).take(pa.array(order))
    flat = flat[found][order]
    scene_pos = np.searchsorted(offsets, flat, side="right") - 1
    keep_scene = np.zeros(scene_ids.size, dtype=bool)
    keep_scene[scene_pos] = True
    kept_candidates = np.repeat(keep_scene, np.diff(offsets))
    sizes = np.diff(offsets)[keep_scene]
    tote = picks["tote_id"].to_pylist()
    if all(t is None for t in tote):
        notes.append("the log names no tote: the bootstrap resamples scenes, not totes")
    kept_ids = scene_ids[keep_scene]
    groups = np.array(
        [t if t is not None else f"scene:{s}" for t, s in zip(tote, kept_ids, strict=True)], object
    )
    source_set, n_sources = _source_set(lake)
    score = candidates["score"].to_numpy(zero_copy_only=False).astype(np.float64)
    return LoggedPicks(
        scene_ids=kept_ids,
        offsets=np.concatenate(([0], np.cumsum(sizes))).astype(np.int64),
        candidate_index=cand_index[kept_candidates],
        picker_score=score[kept_candidates],
        logged=flat - offsets[scene_pos],
        propensity=picks["propensity"].to_numpy(zero_copy_only=False).astype(np.float64),
        outcome_code=np.array(picks["outcome_code"].to_pylist(), dtype=object),
        groups=groups,
        policies=tuple(sorted({str(p) for p in picks["policy"].to_pylist() if p is not None})),
        source_set=source_set,
        n_sources=n_sources,
        notes=tuple(notes),
    )


def _aligned(log: LoggedPicks, rows: pa.Table, column: str) -> NDArray[np.float64]:
    """``rows[column]`` at each candidate of ``log`` (NaN where ``rows`` has none)."""
    keys = pa.table(
        {
            "scene_id": pa.array(np.repeat(log.scene_ids, np.diff(log.offsets)).tolist(), pa.string()),
            "candidate_index": pa.array(log.candidate_index, pa.int64()),
            "position": pa.array(np.arange(log.candidate_index.size), pa.int64()),
        }
    )
    values = rows.select(["scene_id", "candidate_index", column]).cast(
        pa.schema([("scene_id", pa.string()), ("candidate_index", pa.int64()), (column, pa.float64())])
    )
    joined = keys.join(values, ["scene_id", "candidate_index"], join_type="inner")
    out = np.full(log.candidate_index.size, np.nan)
    position = joined["position"].to_numpy(zero_copy_only=False)
    out[position] = joined[column].to_numpy(zero_copy_only=False).astype(np.float64)
    return out


def candidate_scores(lake: Lake, log: LoggedPicks, model_id: str) -> NDArray[np.float64]:
    """The model's stored score of each logged candidate (NaN where it scored none); the picker's is
    the score the cell logged with the candidate."""
    if model_id == "picker":
        return log.picker_score
    return _aligned(log, read_candidate_predictions(lake, model_id=model_id), "score")


def candidate_truth(lake: Lake, log: LoggedPicks) -> dict[str, NDArray[np.float64]] | None:
    """Per rate, the cell's probability of that outcome for each logged candidate (``candidate_truth``:
    ``p_success``, ``p_<code>``; NaN where the cell gives none); None where the lake holds no such
    table (a real cell, or a synthetic one that did not log it)."""
    if not lake.files(TRUTH_TABLE):
        return None
    rows = lake.table(TRUTH_TABLE)
    return {rate: _aligned(log, rows, f"p_{rate}") for rate in RATES if f"p_{rate}" in rows.column_names}
