"""Slice tables: AUC per cell, day, target class, occlusion and segment size, the slices where a
model does worse than the baseline first, and slices too small for an AUC flagged."""

from __future__ import annotations

from typing import TYPE_CHECKING

from pickeval.metrics.multiple import holm_adjust
from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import interval, num, p_value, signed
from pickeval.reports.verdict import VERDICT_LEVEL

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


def _worse(rows: RunRows, models: Sequence[str], column: str, level: float) -> dict[tuple[str, str], float]:
    """(slice value, model) -> Holm-adjusted p of the slices where a model is significantly below the
    baseline, Holm's correction taken over every slice of ``column`` and every model compared."""
    tests = []
    for value in rows.slice_values(column):
        for mid in models:
            if mid == rows.baseline_id:
                continue
            where = {"slice_column": column, "slice_value": value}
            p = rows.value(mid, "delong_p", **where)
            diff = rows.value(mid, "auc_difference", **where)
            if p is not None and diff is not None:
                tests.append((value, mid, p, diff))
    if not tests:
        return {}
    adjusted = holm_adjust([t[2] for t in tests]).tolist()
    return {(v, m): q for (v, m, _, d), q in zip(tests, adjusted, strict=True) if q <= level and d < 0}


def _slice_table(rows: RunRows, models: Sequence[str], column: str, level: float) -> Table:
    compared = [m for m in models if m != rows.baseline_id]
    worse_at = _worse(rows, models, column, level)
    entries: list[tuple[tuple[int, float, float, str], tuple[str, ...], str]] = []
    small: list[str] = []
    for position, value in enumerate(rows.slice_values(column)):
        where = {"slice_column": column, "slice_value": value}
        first = next((r for m in models if (r := rows.get(m, "auc", **where)) is not None), None)
        if first is None:
            continue
        if first.method == "too_small":
            small.append(f"{value} ({first.n_success}/{first.n_failure})")
            continue
        cells = [value, str(first.n), str(first.n_success), str(first.n_failure)]
        for mid in models:
            auc = rows.get(mid, "auc", **where)
            cells.append("small" if auc is None or auc.method == "too_small" else num(auc.value))
            cells.append("" if auc is None or auc.method == "too_small" else interval(auc.low, auc.high))
        worst: tuple[float, str] | None = None
        for mid in compared:
            diff = rows.get(mid, "auc_difference", **where)
            cells.append(signed(diff.value) if diff else "")
            drop = diff.value if diff is not None and (value, mid) in worse_at else None
            if drop is not None and (worst is None or drop < worst[0]):
                worst = (drop, mid)
        if worst is not None:
            q = worse_at[(value, worst[1])]
            flag, key = "worse", (0, worst[0], 0.0, value)
            note = f"{rows.names[worst[1]]} worse than baseline (Holm-adjusted p {p_value(q)})"
        else:
            flag, note, key = "", "", (1, 0.0, float(position), value)
        entries.append((key, (*cells, note), flag))
    entries.sort(key=lambda e: e[0])
    columns = ["slice", "picks", "successes", "failures"]
    for mid in models:
        columns += [f"AUC {rows.names[mid]}", "95%"]
    columns += [f"ΔAUC {rows.names[m]}" for m in compared]
    columns.append("flag")
    if small and not entries:
        # No slice has an AUC: a grid of empty AUC columns would only hide the counts.
        return Table(
            SLICE_TITLES.get(column, column),
            ("slices", "successes/failures of each"),
            ((f"too few ({len(small)})", "; ".join(small)),),
            flags=("small",),
            numeric=False,
            note="No slice has the run's minimum successes and failures for an AUC.",
        )
    table_rows = [e[1] for e in entries]
    flags = [e[2] for e in entries]
    if small:
        # One line for every slice too small for an AUC: a row each would be a screen of "small".
        folded = f"too few ({len(small)})"
        table_rows.append((folded, "", "", "", *([""] * (len(columns) - 5)), "; ".join(small)))
        flags.append("small")
    return Table(
        SLICE_TITLES.get(column, column),
        tuple(columns),
        tuple(table_rows),
        flags=tuple(flags),
        note=f"Slices where a model is significantly below the baseline come first, largest drop first "
        f"(DeLong's paired test per slice, Holm-corrected over the slices and models of the table, level "
        f"{level:g}); the others in their own order. Slices with fewer than the run's minimum successes or "
        "failures share the last line (successes/failures of each).",
    )


def slice_section(rows: RunRows, models: Sequence[str], *, level: float = VERDICT_LEVEL) -> Section | None:
    columns = [c for c in rows.slice_columns() if c not in _NOT_SLICES]
    ordered = [c for c in SLICE_TITLES if c in columns] + [c for c in columns if c not in SLICE_TITLES]
    if not ordered:
        return None
    return Section("Slices", tables=tuple(_slice_table(rows, models, c, level) for c in ordered))
