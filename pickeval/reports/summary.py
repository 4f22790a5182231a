"""The data summary of a report: what the lake holds (cells, days, scenes, picks, outcomes, classes,
splits, quarantine) and its fingerprint, read through the lake's SQL views."""

from __future__ import annotations

import hashlib
from typing import TYPE_CHECKING

from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import percent
from pickeval.schemas.outcomes import OUTCOME_NAMES

if TYPE_CHECKING:
    from pickeval.lake import Lake

__all__ = ["data_fingerprint", "data_summary"]


def data_fingerprint(sources: set[str] | frozenset[str]) -> str:
    """sha256 over the sorted committed source ids: the formula of a checkpoint's training
    fingerprint, so a model card can say whether a model was trained on this very data."""
    return hashlib.sha256("\n".join(sorted(sources)).encode()).hexdigest()


def data_summary(lake: Lake) -> Section:
    """What ``lake`` holds at the snapshot it reads (``as_of``: the report's run's)."""
    from pickeval.sql import connect_sql

    con = connect_sql(lake.path, as_of=lake.as_of)
    cells, first, last, days, scenes, picks, success = con.sql(
        "SELECT count(DISTINCT cell_id), min(date)::VARCHAR, max(date)::VARCHAR, count(DISTINCT date), "
        "count(DISTINCT scene_id), count(*), avg(label::INTEGER) FROM picks"
    ).fetchall()[0]
    sources = lake.committed_sources()
    overview = Table(
        "Lake",
        ("quantity", "value"),
        (
            ("cells", str(cells)),
            ("dates", f"{first} to {last} ({days} day{'' if days == 1 else 's'})" if days else "none"),
            ("scenes", str(scenes)),
            ("picks", str(picks)),
            ("success share", percent(success)),
            ("committed sources", str(len(sources))),
            ("manifest fingerprint", data_fingerprint(sources)[:16]),
        ),
        numeric=False,
    )
    mix: dict[str, dict[str, int]] = {}
    for cell, code, n in con.sql("SELECT cell_id, outcome_code, count(*) FROM picks GROUP BY ALL").fetchall():
        mix.setdefault(str(cell), {})[str(code)] = int(n)
    outcome_rows = []
    for cell in sorted(mix):
        total = sum(mix[cell].values())
        outcome_rows.append(
            (cell, str(total), *(percent(mix[cell].get(c, 0) / total) for c in OUTCOME_NAMES))
        )
    outcomes = Table("Outcome mix per cell", ("cell", "picks", *OUTCOME_NAMES), tuple(outcome_rows))
    class_rows = tuple(
        (str(name), str(n), percent(n / max(picks, 1)), percent(rate))
        for name, n, rate in con.sql(
            "SELECT coalesce(target_class, 'unknown'), count(*), avg(label::INTEGER) FROM pick_features "
            "GROUP BY 1 ORDER BY 2 DESC, 1"
        ).fetchall()
    )
    classes = Table("Class balance", ("target class", "picks", "share", "success rate"), class_rows)
    split_rows = tuple(
        (str(s), str(r), str(n), str(k))
        for s, r, n, k in con.sql(
            "SELECT split, role, count(*), count(DISTINCT scene_id) FROM splits GROUP BY ALL ORDER BY 1, 2"
        ).fetchall()
    )
    splits = Table("Split sizes", ("split", "role", "picks", "scenes"), split_rows)
    quarantine_rows = tuple(
        (str(kind), str(n))
        for kind, n in con.sql(
            "SELECT kind, count(*) FROM quarantine GROUP BY 1 ORDER BY 2 DESC, 1"
        ).fetchall()
    )
    quarantine = Table(
        "Quarantine",
        ("kind", "records"),
        quarantine_rows or (("none", "0"),),
        note="Messages the ingest set aside (orphans, duplicates, bad images); see `pickeval sql`.",
    )
    return Section("Data", tables=(overview, outcomes, classes, splits, quarantine))
