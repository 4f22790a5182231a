"""Slice labels of the evaluated picks: by cell, day, semantic class, occlusion, segment size, or any
column of the ``pick_features`` view.

Continuous columns are bucketed so that each slice holds enough picks for an AUC: occlusion by fixed
edges (comparable across runs), segment size and other numeric columns by quartiles of the evaluated
picks. A pick whose value is missing lands in the slice ``missing``.
"""

from __future__ import annotations

import itertools
import re
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa

from pickeval.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.lake import Lake

__all__ = ["DEFAULT_SLICES", "slice_labels"]

DEFAULT_SLICES: tuple[str, ...] = ("cell_id", "date", "semantic_class", "occlusion", "segment_size")
"""Built-in slices; other names are read as columns of the ``pick_features`` view."""

_BUILTIN_SOURCE = {
    "cell_id": "cell_id",
    "date": "CAST(date AS VARCHAR)",
    "semantic_class": "target_class",
    "occlusion": "occlusion_share",
    "segment_size": "segment_area_cm2",
}
OCCLUSION_EDGES = (0.0, 0.05, 0.2, 0.5)
_IDENTIFIER = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,63}$")
_MAX_CATEGORIES = 12


def _bucket(values: NDArray[np.float64], edges: Sequence[float]) -> list[str]:
    labels = [f"[{a:.3g}, {b:.3g})" for a, b in itertools.pairwise(edges)] + [f">= {edges[-1]:.3g}"]
    index = np.searchsorted(np.asarray(edges), values, side="right") - 1
    return [
        "missing" if not np.isfinite(v) else labels[max(int(i), 0)]
        for v, i in zip(values, index, strict=True)
    ]


def _quartiles(values: NDArray[np.float64]) -> list[str]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return ["missing"] * values.size
    edges = np.unique(np.quantile(finite, [0.0, 0.25, 0.5, 0.75]))
    return _bucket(values, edges.tolist())


def _labels(name: str, column: pa.ChunkedArray) -> list[str]:
    if pa.types.is_floating(column.type) or pa.types.is_integer(column.type):
        values = column.to_numpy(zero_copy_only=False).astype(np.float64)
        if name == "occlusion":
            return _bucket(values, OCCLUSION_EDGES)
        distinct = np.unique(values[np.isfinite(values)])
        if name == "segment_size" or distinct.size > _MAX_CATEGORIES:
            return _quartiles(values)
        return ["missing" if not np.isfinite(v) else f"{v:g}" for v in values]
    return ["missing" if v is None else str(v) for v in column.to_pylist()]


def slice_labels(lake: Lake, pick_ids: Sequence[str], names: Sequence[str]) -> dict[str, NDArray[np.str_]]:
    """One label per pick of ``pick_ids`` (in that order) for every slice of ``names``."""
    from pickeval.sql import connect_sql

    if not names:
        return {}
    con = connect_sql(lake.path, as_of=lake.as_of)  # the snapshot the run reads
    available = {row[0] for row in con.sql("DESCRIBE pick_features").fetchall()}
    select: list[str] = []
    for name in names:
        source = _BUILTIN_SOURCE.get(name)
        if source is None:
            if not _IDENTIFIER.match(name) or name not in available:
                msg = (
                    f"slice {name!r}: not a built-in slice ({', '.join(DEFAULT_SLICES)}) nor a column of "
                    "the pick_features view (`pickeval sql --lake LAKE 'DESCRIBE pick_features'`)"
                )
                raise ConfigError(msg)
            source = f'"{name}"'
        select.append(f'{source} AS "s_{len(select)}"')
    con.register("_evaluated", pa.table({"pick_id": pa.array(list(pick_ids), pa.string())}))
    query = (
        f"SELECT e.pick_id, {', '.join(select)} FROM _evaluated AS e LEFT JOIN pick_features USING (pick_id)"
    )
    table = con.sql(query).to_arrow_table()
    # One row per pick in the caller's order (the join may reorder; a pick has one features row).
    order = {p: k for k, p in enumerate(table.column("pick_id").to_pylist())}
    take = pa.array([order[p] for p in pick_ids], pa.int64())
    table = table.take(take)
    return {name: np.array(_labels(name, table.column(f"s_{k}")), dtype=str) for k, name in enumerate(names)}
