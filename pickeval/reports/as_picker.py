"""The report section "As the picker": each model's off-policy estimates beside the logged rates.

From the stored rows of the newest `pickeval policy-eval` run that holds a model of the report; no
section when the lake holds none (a report never evaluates). A rate is printed with its interval only
where the interval says something; otherwise the cell says "too few to tell" (or "not estimated"),
and the row says why.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow.compute as pc

from pickeval.evaluate.policy_rows import TABLE, PolicyRow, rows_of, shown_value
from pickeval.lake.results import read_result
from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import num

if TYPE_CHECKING:
    from collections.abc import Sequence

    import pyarrow as pa

    from pickeval.lake import Lake

__all__ = ["AS_PICKER_ESTIMATORS", "MODEL_BASED", "as_picker_section", "states_a_rate"]

AS_PICKER_ESTIMATORS: tuple[str, ...] = ("ips", "snips", "dm", "dr")
MODEL_BASED: tuple[str, ...] = ("dm",)
"""Estimators whose interval holds their reward model fixed: a stated DM row is narrow and can be wrong
(20 seeds of the off-policy study: it held the one-step truth in 1 of 43 stated rows), so it alone
never makes a row's rate stated."""


def states_a_rate(cells: Sequence[PolicyRow]) -> bool:
    """Whether a row of the section states its rate: some estimator whose interval carries the log's
    sampling (IPS, SNIPS, DR) is ``ok``; a row stated by DM alone is flagged small."""
    return any(c.status == "ok" and c.estimator not in MODEL_BASED for c in cells)


"""The estimators the section prints (switch-DR and DR-shrinkage, at their default thresholds of
infinity, equal DR; every estimator is in the table `policy_evaluations`)."""


def _newest_run(lake: Lake, model_ids: Sequence[str]) -> pa.Table | None:
    """The rows of the newest policy run holding a target of ``model_ids``."""
    rows = read_result(lake, TABLE, filter=pc.field("model_id").isin(list(model_ids)))
    if rows.num_rows == 0:
        return None
    runs = sorted(set(zip(rows["created_at"].to_pylist(), rows["run_id"].to_pylist(), strict=True)))
    return read_result(lake, TABLE, filter=pc.field("run_id") == runs[-1][1])


def _cell(row: PolicyRow | None) -> str:
    if row is None:
        return "n/a"
    return shown_value(row.estimate, row.low, row.high, row.status, row.reason, why=False)


def as_picker_section(lake: Lake, model_ids: Sequence[str], names: dict[str, str]) -> Section | None:
    """The section of the newest policy run holding one of ``model_ids``; None when there is none."""
    table = _newest_run(lake, model_ids)
    if table is None:
        return None
    rows = rows_of(table)
    by_key = {(r.model_id, r.rate, r.estimator): r for r in rows}
    logged = {r.rate: r for r in rows if r.role == "logging"}
    targets = list(dict.fromkeys(r.model_id for r in rows if r.role == "target"))
    rates = list(dict.fromkeys(r.rate for r in rows))
    has_truth = any(r.truth is not None for r in rows)
    table_rows, flags = [], []
    for mid in targets:
        for rate in rates:
            cells = [r for e in AS_PICKER_ESTIMATORS if (r := by_key.get((mid, rate, e))) is not None]
            if not cells:
                continue
            first = cells[0]
            name = names.get(mid, first.model_name)
            row = [name, rate, _cell(logged.get(rate))]
            row += [_cell(by_key.get((mid, rate, e))) for e in AS_PICKER_ESTIMATORS]
            if has_truth:
                row.append(num(first.truth, 4) if first.truth is not None else "not logged")
            row += [f"{first.effective_sample_size:.0f}", str(first.matches)]
            # Why a cell says nothing (or the caveat of one that does): each reason once, with its estimators.
            shared: dict[str, list[str]] = {}
            observed = logged.get(rate)
            for c in ([observed] if observed is not None else []) + cells:
                if c.reason:  # why a cell says nothing, or the caveat of one that does
                    shared.setdefault(c.reason, []).append("logged" if c.role == "logging" else c.estimator)
            row.append("; ".join(f"{', '.join(who)}: {reason}" for reason, who in shared.items()))
            table_rows.append(tuple(row))
            flags.append("" if states_a_rate(cells) else "small")
    columns = ["model", "rate", "logged", *(e.upper().replace("_", "-") for e in AS_PICKER_ESTIMATORS)]
    columns += [*(["one-step truth"] if has_truth else []), "ESS", "matches", "why"]
    run = table.slice(0, 1).to_pylist()[0]
    rule = run["rule"] if run["threshold"] is None else f"{run['rule']} {run['threshold']:g}"
    if run["threshold"] is not None:
        rule += ": rates per pick the model makes, on the scenes it picks in"
    n_scenes = next(r.n_scenes for r in rows if r.role == "logging")
    note = (
        "Each estimate with its tote-bootstrap interval (in brackets) where the interval says something; "
        "too few to tell where fewer scenes match the model's choice than the run's minimum, fewer than "
        "its minimum of them hold the outcome, or the interval is wider than the logged rate (above one "
        "half: than its complement)."
    )
    paragraph = (
        f"What each model would do as the cell's picker, estimated off-policy from the exploration log "
        f"(policy-eval run {run['run_id']} of {run['created_at']:%Y-%m-%d %H:%M} UTC, rule {rule}): "
        f"{n_scenes} logged scenes of {run['n_sources']} sources (source set {run['source_set']}), logging "
        f"policy {run['logging_policies'] or 'unnamed'}, {run['confidence']:.0%} intervals. The logged "
        "column is the logging policy's own observed rate; "
        "ESS is the effective sample size of the importance weights (the scenes' worth of evidence about "
        "the model's choices) and matches the scenes whose logged pick is the model's choice."
        + (
            " The one-step truth is the cell's own probability of the outcome for the chosen candidate, "
            "averaged over the same scenes."
            if has_truth
            else ""
        )
    )
    table = Table("As the picker", tuple(columns), tuple(table_rows), note=note, flags=tuple(flags))
    return Section("As the picker", paragraphs=(paragraph,), tables=(table,))
