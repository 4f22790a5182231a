"""Batch prediction into the ``predictions`` table, and naming models (checkpoint folder or built-in).

`predict` scores the picks of the lake (or of one split) that the model has no prediction for yet and
writes them one file per partition (``pred-<model_id[:16]>-<digest>.parquet``): re-running is a no-op,
and picks arriving later are scored by the next run. A model's ``model_id`` is its checkpoint's content
hash, so a retrained model never mixes with the old one's rows.

A prediction is keyed on its inputs as well: it records the ``source_id`` of the picks row it scored,
as features do. A source re-ingested with other content keeps its pick ids but gets a new
``source_id``, so its old predictions are stale: readers never see them (`read_predictions` returns
current rows only), and the next write of the model removes them from its files.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.errors import ConfigError, ModelError
from pickeval.lake import Lake
from pickeval.lake.reader import read_files
from pickeval.lake.results import read_result, write_partitioned
from pickeval.models.builtin import BUILTIN_MODELS
from pickeval.models.checkpoint import ModelNotFoundError, read_checkpoint
from pickeval.models.contract import pick_sources
from pickeval.schemas.results import PREDICTIONS
from pickeval.schemas.tabular import Tabular
from pickeval.splits import read_split

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import NDArray

    from pickeval.models.contract import Model, ModelInfo

__all__ = [
    "ModelRef",
    "PredictionReport",
    "load_model",
    "predict",
    "read_predictions",
    "scores_of",
    "store_scores",
]

ModelRef = str | Path


@dataclass(frozen=True)
class PredictionReport(Tabular):
    model_id: str
    name: str
    written: int  # picks scored by this call
    up_to_date: int  # picks that had a current prediction already
    unscored: int  # picks the model cannot score (no current features row of its feature set)
    rescored: int = 0  # picks whose stored prediction was stale (their source was re-ingested)
    scope: str = ""  # the picks asked for, when not the whole lake: "split 'x'", "split 'x', role test"

    def to_arrow(self) -> pa.Table:
        """One row: the model and how many picks were scored, up to date or without inputs."""
        return pa.Table.from_pylist([asdict(self)])

    def lines(self) -> list[str]:
        if self.written + self.up_to_date + self.unscored == 0:
            where = self.scope or "the lake"
            return [f"{self.name} ({self.model_id[:12]}): nothing to score: {where} holds no picks"]
        line = (
            f"{self.name} ({self.model_id[:12]}): {self.written} predictions written, "
            f"{self.up_to_date} up to date"
        )
        if self.rescored:
            line += f" ({self.rescored} re-scored: their source was re-ingested with other content)"
        return [line + (f", {self.unscored} picks without inputs" if self.unscored else "")]


def load_model(ref: ModelRef | Model) -> Model:
    """A model by built-in name (``picker``, ``oracle``), checkpoint folder, or as it is."""
    if not isinstance(ref, str | Path):
        return ref
    if isinstance(ref, str) and ref in BUILTIN_MODELS:
        return BUILTIN_MODELS[ref]
    folder = Path(ref)
    if not folder.is_dir():
        msg = f"model {str(ref)!r}: neither a built-in ({', '.join(BUILTIN_MODELS)}) nor a checkpoint folder"
        raise ModelNotFoundError(msg)
    kind = read_checkpoint(folder).kind
    if kind == "shallow":
        from pickeval.models.shallow import ShallowModel

        return ShallowModel.load(folder)
    if kind in ("deep", "fused"):  # the fused model is the deep network with expert features
        try:
            from pickeval.models.deep.model import DeepModel
        except ImportError as err:
            msg = f"{folder}: a deep model needs torch: pip install 'pickeval[deep]' ({err})"
            raise ModelError(msg) from err
        return DeepModel.load(folder)
    msg = f"{folder}: model kind {kind!r} is not known to this pickeval; upgrade pickeval"
    raise ModelError(msg)


def read_predictions(lake: Lake | Path | str, model_id: str) -> pa.Table:
    """The current predictions of ``model_id``: rows whose pick is in the lake with the source it was
    scored from (a row of a re-ingested source, or of a writer that recorded none, is stale)."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    rows = read_result(store, "predictions", filter=pc.field("model_id") == model_id)
    return rows.filter(pa.array(_current_mask(rows, pick_sources(store)), pa.bool_()))


def _current_mask(rows: pa.Table, sources: Mapping[str, str]) -> list[bool]:
    ids = rows.column("pick_id").to_pylist()
    scored_from = (
        rows.column("source_id").to_pylist() if "source_id" in rows.column_names else [None] * len(ids)
    )
    return [s is not None and sources.get(p) == s for p, s in zip(ids, scored_from, strict=True)]


def _stale_count(lake: Lake, model_id: str, pick_ids: Sequence[str]) -> int:
    """How many of ``pick_ids`` have only stale rows of ``model_id`` (the caller knows they have no
    current one)."""
    rows = read_result(lake, "predictions", filter=pc.field("model_id") == model_id)
    return len(set(rows.column("pick_id").to_pylist()) & set(pick_ids))


def remove_stale_predictions(lake: Lake, model_id: str) -> int:
    """Take the stale rows of ``model_id`` (see `read_predictions`) out of the lake: the files that
    hold some leave it and their other rows come back in new files, in one transaction; the caller
    holds the lake's lock. Returns the rows removed."""
    sources = pick_sources(lake)
    gone, kept, removed = [], [], 0
    for path in lake.files("predictions"):
        if not path.name.startswith(f"pred-{model_id[:16]}-"):
            continue
        rows = read_files([path], "predictions", schema=PREDICTIONS)  # with its partition columns
        models = rows.column("model_id").to_pylist()
        current = _current_mask(rows, sources)
        keep = [c or m != model_id for c, m in zip(current, models, strict=True)]
        if not all(keep):
            removed += keep.count(False)
            gone.append(path)
            kept.append(rows.filter(pa.array(keep, pa.bool_())))
    if gone:
        rest = pa.concat_tables(kept)
        prefix = f"pred-{model_id[:16]}"
        write_partitioned(lake, "predictions", rest, prefix=prefix, key="pick_id", replaces=gone)
    return removed


def score_problem(info: ModelInfo, asked: Sequence[str], ids: Sequence[str], scores: object) -> str:
    """Why a model's scores cannot be stored ('' when they can): wrong shapes, unknown or repeated
    picks, NaN or infinite values, probabilities outside [0, 1]."""
    values = np.asarray(scores)
    where = f"{info.name} ({info.model_id[:12]})"
    if values.ndim != 1 or values.shape[0] != len(ids):
        return (
            f"{where}: {values.shape} scores for {len(ids)} picks; expected one score per pick (wrong shapes)"
        )
    if not np.issubdtype(values.dtype, np.number):
        return f"{where}: scores of dtype {values.dtype}, expected numbers"
    if len(set(ids)) != len(ids) or not set(ids) <= set(asked):
        return f"{where}: scores for picks it was not asked for, or twice for one pick"
    if not np.isfinite(values).all():
        bad = int((~np.isfinite(values)).sum())
        return (
            f"{where}: {bad} of {values.size} NaN or infinite scores; the checkpoint is broken, retrain it "
            "(the model's own output: those picks had their inputs)"
        )
    if info.score_kind == "probability" and values.size and (values.min() < 0 or values.max() > 1):
        return f"{where}: probabilities outside [0, 1]; the checkpoint is broken, retrain it"
    return ""


def check_role(split: str | None, role: str | None) -> None:
    """Refuse a role without its split (`ConfigError`)."""
    if role is not None and split is None:
        msg = f"--role {role}: a role belongs to a split; give --split too (`pickeval split` made them)"
        raise ConfigError(msg)


def predict(
    lake: Lake | Path | str,
    model: ModelRef | Model,
    *,
    split: str | None = None,
    role: str | None = None,
    pick_ids: Sequence[str] | None = None,
) -> PredictionReport:
    """Score every pick of ``lake`` (or of ``split``, one ``role`` of it, or only ``pick_ids``) not yet
    scored by ``model``."""
    check_role(split, role)
    store = lake if isinstance(lake, Lake) else Lake(lake)
    loaded = load_model(model)
    info = loaded.info
    with store.lock("pickeval predict"):
        picks = store.table("picks", columns=["pick_id"])
        if pick_ids is not None:
            picks = picks.filter(pc.is_in(picks["pick_id"], pa.array(list(pick_ids), pa.string())))
        elif split is not None:
            members = read_split(store, split, role=role).column("pick_id")
            picks = picks.filter(pc.is_in(picks["pick_id"], members))
        scope = "the picks asked for" if pick_ids is not None else ""
        if split is not None and pick_ids is None:
            scope = f"split {split!r}" + (f", role {role}," if role is not None else "")
        done = read_predictions(store, info.model_id).column("pick_id")
        todo = picks.filter(pc.invert(pc.is_in(picks["pick_id"], done)))
        if todo.num_rows == 0:
            return PredictionReport(info.model_id, info.name, 0, picks.num_rows, 0, scope=scope)
        asked = todo.column("pick_id").to_pylist()
        stale = _stale_count(store, info.model_id, asked)
        if stale:
            remove_stale_predictions(store, info.model_id)
        ids, scores = loaded.predict(store, asked)
        problem = score_problem(info, asked, ids, scores)
        if problem:
            raise ModelError(_checkpoint_named(model, problem))
        n = _write_scores(store, info, ids, np.asarray(scores, np.float64))
    up_to_date = picks.num_rows - todo.num_rows
    return PredictionReport(
        info.model_id, info.name, n, up_to_date, todo.num_rows - n, rescored=stale, scope=scope
    )


def _checkpoint_named(model: ModelRef | Model, problem: str) -> str:
    """``problem`` led by the checkpoint folder, when the model was named by one."""
    if isinstance(model, str | Path) and str(model) not in BUILTIN_MODELS:
        return f"checkpoint {model}: {problem}"
    return problem


def _write_scores(lake: Lake, info: ModelInfo, ids: Sequence[str], scores: NDArray[np.float64]) -> int:
    """Write the scores of picks ``ids`` of the lake, each with the source of its picks row (the caller
    holds the lake's lock); returns the rows written."""
    picks = lake.table("picks", columns=["pick_id", "scene_id", "source_id", "cell_id", "date"])
    scored = pa.table({"pick_id": pa.array(list(ids), pa.string()), "score": pa.array(scores, pa.float64())})
    rows = picks.join(scored, "pick_id", join_type="inner")
    n = int(rows.num_rows)
    rows = rows.append_column("model_id", pa.array([info.model_id] * n, pa.string()))
    rows = rows.append_column("model_name", pa.array([info.name] * n, pa.string()))
    rows = rows.append_column("model_kind", pa.array([info.kind] * n, pa.string()))
    if n:
        write_partitioned(
            lake,
            "predictions",
            rows.select(PREDICTIONS.names),
            prefix=f"pred-{info.model_id[:16]}",
            key="pick_id",
        )
    return n


def store_scores(lake: Lake, info: ModelInfo, scores: Mapping[str, float]) -> int:
    """Write those of ``scores`` (pick id -> score, computed elsewhere: a worker) that the
    ``predictions`` table lacks; the caller holds the lake's lock. Returns the rows written;
    `ModelError` when the scores cannot be stored (see `score_problem`)."""
    done = set(read_predictions(lake, info.model_id).column("pick_id").to_pylist())
    ids = [p for p in scores if p not in done]
    if _stale_count(lake, info.model_id, ids):
        remove_stale_predictions(lake, info.model_id)
    values = np.array([scores[p] for p in ids], np.float64)
    problem = score_problem(info, ids, ids, values)
    if problem:
        raise ModelError(problem)
    return _write_scores(lake, info, ids, values) if ids else 0


def scores_of(lake: Lake, model_id: str, pick_ids: Sequence[str]) -> dict[str, float]:
    """Stored scores of ``model_id`` for ``pick_ids`` (those it has)."""
    rows = read_predictions(lake, model_id)
    rows = rows.filter(pc.is_in(rows["pick_id"], pa.array(list(pick_ids), pa.string())))
    ids = rows.column("pick_id").to_pylist()
    values = rows.column("score").to_numpy(zero_copy_only=False).astype(np.float64)
    return dict(zip(ids, values.tolist(), strict=True))
