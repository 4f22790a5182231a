"""The ``candidate_predictions`` table: every logged candidate of a scene scored by one model.

A row is keyed by ``(model_id, scene_id, candidate_index)`` and records the ``source_id`` of its
scene's rows (``scenes.source_id``; ingest writes a scene's candidates from the same source). A source
re-ingested with other content keeps its scene ids but gets a new ``source_id``: the old rows are
stale, `read_candidate_predictions` never returns them, and the next write of the model removes them
from its files. Files are named ``cpred-<model_id[:16]>-<digest>.parquet`` and written through
`pickeval.lake.results.write_partitioned`, one per partition, as ``predictions`` are.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from pickeval.features.candidates import scene_sources
from pickeval.lake import Lake
from pickeval.lake.reader import read_files
from pickeval.lake.results import read_result, write_partitioned
from pickeval.schemas.results import CANDIDATE_PREDICTIONS

if TYPE_CHECKING:
    from collections.abc import Mapping
    from pathlib import Path

    from numpy.typing import NDArray

    from pickeval.models.contract import ModelInfo

__all__ = [
    "current_mask",
    "read_candidate_predictions",
    "remove_stale_candidate_predictions",
    "write_candidate_scores",
]

TABLE = "candidate_predictions"


def current_mask(rows: pa.Table, sources: Mapping[str, str]) -> NDArray[np.bool_]:
    """Rows whose scene is in the lake with the source they were scored from."""
    scenes = rows.column("scene_id").to_pylist()
    scored_from = rows.column("source_id").to_pylist()
    return np.array(
        [s is not None and sources.get(scene) == s for scene, s in zip(scenes, scored_from, strict=True)],
        dtype=bool,
    )


def read_candidate_predictions(lake: Lake | Path | str, *, model_id: str) -> pa.Table:
    """The current candidate predictions of ``model_id`` (``CANDIDATE_PREDICTIONS`` columns): rows
    whose scene is in the lake with the source it was scored from; a row of a re-ingested source, or of
    a writer that recorded none, is stale and never returned."""
    store = lake if isinstance(lake, Lake) else Lake(lake)
    rows = read_result(store, TABLE, filter=pc.field("model_id") == model_id)
    return rows.filter(pa.array(current_mask(rows, scene_sources(store)), pa.bool_()))


def _file_prefix(model_id: str) -> str:
    return f"cpred-{model_id[:16]}"


def remove_stale_candidate_predictions(lake: Lake, model_id: str) -> int:
    """Take the stale rows of ``model_id`` out of the lake: the files that hold some leave it and their
    other rows come back in new files, in one transaction; the caller holds the lake's lock. Returns
    the rows removed."""
    sources = scene_sources(lake)
    gone, kept, removed = [], [], 0
    for path in lake.files(TABLE):
        if not path.name.startswith(_file_prefix(model_id) + "-"):
            continue
        rows = read_files([path], TABLE, schema=CANDIDATE_PREDICTIONS)  # with its partition columns
        other_model = np.array([m != model_id for m in rows.column("model_id").to_pylist()], dtype=bool)
        keep = current_mask(rows, sources) | other_model
        if not keep.all():
            removed += int((~keep).sum())
            gone.append(path)
            kept.append(rows.filter(pa.array(keep, pa.bool_())))
    if gone:
        rest = pa.concat_tables(kept)
        write_partitioned(lake, TABLE, rest, prefix=_file_prefix(model_id), key="scene_id", replaces=gone)
    return removed


def write_candidate_scores(
    lake: Lake,
    info: ModelInfo,
    candidates: pa.Table,
    scores: NDArray[np.float64],
) -> int:
    """Write ``scores`` of ``candidates`` (a table with ``scene_id`` and ``candidate_index``, one score
    per row) with the source, cell and day of each candidate's scenes row; candidates of a scene the
    lake has no scenes row for are left out. The caller holds the lake's lock; returns the rows written."""
    scored = pa.table(
        {
            "scene_id": candidates.column("scene_id").cast(pa.string()),
            "candidate_index": candidates.column("candidate_index").cast(pa.int32()),
            "score": pa.array(np.asarray(scores, np.float64), pa.float64()),
        }
    )
    scenes = lake.table("scenes", columns=["scene_id", "source_id", "cell_id", "date"])
    rows = scored.join(scenes, "scene_id", join_type="inner")
    n = int(rows.num_rows)
    if not n:
        return 0
    for column, value in (("model_id", info.model_id), ("model_name", info.name), ("model_kind", info.kind)):
        rows = rows.append_column(column, pa.array([value] * n, pa.string()))
    write_partitioned(
        lake,
        TABLE,
        rows.select(CANDIDATE_PREDICTIONS.names),
        prefix=_file_prefix(info.model_id),
        key="scene_id",
    )
    return n
