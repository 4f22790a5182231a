"""The model contract: what every model kind offers, and the only way model inputs leave the lake.

Inputs come from an allow-list, never from "every column but the label": the expert features of the
``features`` table (`FEATURE_NAMES`) and, for the deep models, the ``crops`` table. Columns that reveal
the outcome (``duration``, ``outcome_stamp``, ``lifted_instance_ids``, ``outcome``, ``outcome_code``,
``label``, anything of ``sim_truth`` or ``candidate_truth``) are not on it, and asking for one raises
`ModelError`; so are the identifiers of a group of picks (``tote_id``), which a split groups by and a
model would only memorise.
A features file carrying an extra column is read for the allowed columns only. Labels are read separately
(`labels_of`), for the training target and the metrics, and never join the inputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.errors import ModelError
from pickeval.features.registry import (
    FEATURE_NAMES,
    FEATURE_SET_VERSION,
    FEATURES_BY_NAME,
    FEATURES_SCHEMA,
    of_feature_set,
)
from pickeval.schemas.lake import CANDIDATE_TRUTH, PARTITION_COLUMNS, SIM_TRUTH

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.lake import Lake

__all__ = [
    "GROUP_ID_COLUMNS",
    "INPUT_ALLOW_LIST",
    "OUTCOME_COLUMNS",
    "FeatureMatrix",
    "Model",
    "ModelInfo",
    "ScoreKind",
    "check_inputs",
    "feature_matrix",
    "labels_of",
    "pick_sources",
]

INPUT_ALLOW_LIST: dict[str, tuple[str, ...]] = {
    "features": FEATURE_NAMES,
    # The executed candidate as the picker chose it, before anything happened (the deep model's query).
    "picks": (
        "pixel_u",
        "pixel_v",
        "x",
        "y",
        "z",
        "approach_x",
        "approach_y",
        "approach_z",
        "wrist_rotation",
        "cup_mask",
        "target_instance_id",
        "cup_x",
        "cup_y",
        "cup_radius",
    ),
    # The deep model's images of the pick (pickeval.features.crop_table).
    "crops": (
        "window_x0",
        "window_y0",
        "window_side",
        "floor_depth_mm",
        "rgb",
        "depth",
        "semantic",
        "pick_location",
    ),
}
"""Table -> the columns a model may read as inputs."""

OUTCOME_COLUMNS: frozenset[str] = frozenset(
    {"duration", "outcome_stamp", "lifted_instance_ids", "outcome", "outcome_code", "label"}
    | (set(SIM_TRUTH.names) - {"pick_id", "attempt_id", *PARTITION_COLUMNS})
    | (set(CANDIDATE_TRUTH.names) - {"scene_id", "candidate_index", *PARTITION_COLUMNS})
)
"""Columns that reveal what happened: never a model input, whatever the allow-list says."""

GROUP_ID_COLUMNS: frozenset[str] = frozenset({"tote_id"})
"""Identifiers of a group of correlated picks (a split may group by them): never a model input, whatever
the allow-list says; a model reading one learns which tote a pick came from, not whether it holds."""

ScoreKind = Literal["probability", "ranking"]


@dataclass(frozen=True)
class ModelInfo:
    """What identifies a model in predictions and evaluations."""

    model_id: str  # the checkpoint's content hash; the name for the built-ins
    name: str
    kind: str  # picker, oracle, shallow
    score_kind: ScoreKind  # "ranking": higher is better but not a probability (the picker's score)
    feature_set_version: int | None = None
    split: str | None = None  # the split it was trained on


@dataclass(frozen=True)
class FeatureMatrix:
    """Model inputs of some picks: one row per pick, columns in ``names`` order, NaN = missing."""

    pick_ids: list[str]
    values: NDArray[np.float32]
    names: tuple[str, ...]

    @property
    def categorical(self) -> tuple[bool, ...]:
        return tuple(FEATURES_BY_NAME[n].kind == "categorical" for n in self.names)


class Model(Protocol):
    """Every model kind: a score in [0, 1] (or, for the picker, its ranking score) per pick."""

    @property
    def info(self) -> ModelInfo: ...

    def predict(self, lake: Lake, pick_ids: Sequence[str]) -> tuple[list[str], NDArray[np.float64]]:
        """Scores of those of ``pick_ids`` the model can score, in the order returned."""
        ...


def check_inputs(table: str, columns: Sequence[str]) -> tuple[str, ...]:
    """``columns`` if every one is on the allow-list of ``table``; `ModelError` otherwise."""
    allowed = INPUT_ALLOW_LIST.get(table)
    if allowed is None:
        msg = f"table {table!r} is not a model input; inputs come from {', '.join(INPUT_ALLOW_LIST)}"
        raise ModelError(msg)
    revealing = [c for c in columns if c in OUTCOME_COLUMNS]
    if revealing:
        msg = f"column(s) {', '.join(revealing)} reveal the pick's outcome and never enter a model"
        raise ModelError(msg)
    groups = [c for c in columns if c in GROUP_ID_COLUMNS]
    if groups:
        msg = f"column(s) {', '.join(groups)} name a group of picks (a tote), not a pick: never a model input"
        raise ModelError(msg)
    unknown = [c for c in columns if c not in allowed]
    if unknown:
        listed = (
            "the expert features (`pickeval features --list`)" if table == "features" else ", ".join(allowed)
        )
        msg = f"column(s) {', '.join(unknown)} of {table!r} are not model inputs; allowed: {listed}"
        raise ModelError(msg)
    return tuple(columns)


def pick_sources(lake: Lake) -> dict[str, str]:
    """Each pick of the lake -> the ``source_id`` of its picks row. A row derived from a pick (its
    features, crops, predictions) under another source was made from content the lake no longer holds."""
    picks = lake.table("picks", columns=["pick_id", "source_id"])
    return dict(zip(picks.column("pick_id").to_pylist(), picks.column("source_id").to_pylist(), strict=True))


def feature_matrix(
    lake: Lake,
    pick_ids: Sequence[str] | None = None,
    *,
    names: Sequence[str] = FEATURE_NAMES,
    feature_set_version: int = FEATURE_SET_VERSION,
) -> FeatureMatrix:
    """The expert features ``names`` of ``pick_ids`` (default: every pick with features) from rows of
    ``feature_set_version``. Picks without such a row, or whose row was computed from a source re-ingested
    since with other content, are left out (see ``FeatureMatrix.pick_ids``)."""
    columns = check_inputs("features", list(names))
    rows = lake.table(
        "features",
        columns=["pick_id", "feature_set_version", "source_id", *columns],
        schema=FEATURES_SCHEMA,
        filter=pc.field("feature_set_version") == feature_set_version,
        files=of_feature_set(feature_set_version),
    )
    if pick_ids is not None:
        rows = rows.filter(pc.is_in(rows["pick_id"], pa.array(list(pick_ids), pa.string())))
    # A row computed from a source since re-ingested with other content is stale until `pickeval features`.
    sources = pick_sources(lake)
    computed_from = rows.column("source_id").to_pylist()
    current = [
        s is None or sources.get(p, s) == s
        for p, s in zip(rows.column("pick_id").to_pylist(), computed_from, strict=True)
    ]
    rows = rows.filter(pa.array(current, pa.bool_())).drop_columns(["source_id"])
    # One row per pick: a pick recomputed under the same version keeps its first row.
    ids = rows.column("pick_id").to_pylist()
    _, first = np.unique(np.array(ids, dtype=object), return_index=True)
    first.sort()
    rows = rows.take(pa.array(first)) if first.size != len(ids) else rows
    values = (
        np.column_stack([rows.column(c).to_numpy(zero_copy_only=False).astype(np.float32) for c in columns])
        if columns
        else np.empty((rows.num_rows, 0), np.float32)
    )
    return FeatureMatrix(
        rows.column("pick_id").to_pylist(), values.reshape(rows.num_rows, len(columns)), columns
    )


def labels_of(lake: Lake, pick_ids: Sequence[str]) -> tuple[NDArray[np.bool_], NDArray[np.int64], list[str]]:
    """Success labels, outcome codes and scene ids of ``pick_ids`` in that order (targets and metrics
    only: never inputs). `ModelError` when a pick is missing from the picks table."""
    picks = lake.table("picks", columns=["pick_id", "scene_id", "label", "outcome"])
    index = {p: k for k, p in enumerate(picks.column("pick_id").to_pylist())}
    missing = [p for p in pick_ids if p not in index]
    if missing:
        msg = (
            f"{len(missing)} pick(s) are not in the picks table (e.g. {missing[0]}); was the lake "
            "re-ingested? Run `pickeval split` again to add the picks there are now"
        )
        raise ModelError(msg)
    order = pa.array([index[p] for p in pick_ids], pa.int64())
    taken = picks.take(order)
    labels = taken.column("label").to_numpy(zero_copy_only=False).astype(bool)
    outcomes = taken.column("outcome").to_numpy(zero_copy_only=False).astype(np.int64)
    return labels, outcomes, taken.column("scene_id").to_pylist()
