"""Slice tables: AUC per cell, day, target class, occlusion and segment size, the slices where a
model does worse than the baseline first, and slices too small for an AUC flagged."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import interval, num, p_value, signed

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.reports.stored import RunRows

__all__ = ["SLICE_TITLES", "slice_section"]

SLICE_TITLES = {
    "semantic_class": "Target class",
    "cell_id": "Cell",
    "date": "Day",
    "occlusion": "Occlusion share",
    "segment_size": "Segment area (cm², quartiles)",
}
_NOT_SLICES = {"acceptance", "fpr", "recall", "probability_bin"}


def _slice_table(rows: RunRows, models: Sequence[str], column: str) -> Table:
    compared = [m for m in models if m != rows.baseline_id]
    entries: list[tuple[tuple[int, float, str], tuple[str, ...], str]] = []
    for value in rows.slice_values(column):
        where = {"slice_column": column, "slice_value": value}
        first = next((r for m in models if (r := rows.get(m, "auc", **where)) is not None), None)
        if first is None:
            continue
        small = first.method == "too_small"
        cells = [value, str(first.n), str(first.n_success), str(first.n_failure)]
        worst: tuple[float, str, float | None] | None = None
        for mid in models:
            auc = rows.get(mid, "auc", **where)
            cells.append("small" if auc is None or auc.method == "too_small" else num(auc.value))
            cells.append("" if auc is None or auc.method == "too_small" else interval(auc.low, auc.high))
        for mid in compared:
            diff = rows.get(mid, "auc_difference", **where)
            cells.append(signed(diff.value) if diff else "")
            if (
                diff is not None
                and diff.value is not None
                and diff.value < 0
                and (worst is None or diff.value < worst[0])
            ):
                worst = (diff.value, mid, rows.value(mid, "delong_p", **where))
        if small:
            flag, note, key = "small", "too few successes or failures for an AUC", (2, 0.0, value)
        elif worst is not None:
            flag, key = "worse", (0, worst[0], value)
            note = f"{rows.names[worst[1]]} worse than baseline (p {p_value(worst[2])})"
        else:
            flag, note, key = "", "", (1, 0.0, value)
        entries.append((key, (*cells, note), flag))
    entries.sort(key=lambda e: e[0])
    columns = ["slice", "picks", "successes", "failures"]
    for mid in models:
        columns += [f"AUC {rows.names[mid]}", "95%"]
    columns += [f"ΔAUC {rows.names[m]}" for m in compared]
    columns.append("flag")
    return Table(
        SLICE_TITLES.get(column, column),
        tuple(columns),
        tuple(e[1] for e in entries),
        flags=tuple(e[2] for e in entries),
        note="Slices where a model's AUC is below the baseline's come first (largest drop first); "
        "small slices (fewer than the run's minimum successes or failures) are flagged and last.",
    )


def slice_section(rows: RunRows, models: Sequence[str]) -> Section | None:
    columns = [c for c in rows.slice_columns() if c not in _NOT_SLICES]
    ordered = [c for c in SLICE_TITLES if c in columns] + [c for c in columns if c not in SLICE_TITLES]
    if not ordered:
        return None
    return Section("Slices", tables=tuple(_slice_table(rows, models, c) for c in ordered))
