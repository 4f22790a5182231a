"""The leaderboard of the checkpoint registry: every checkpoint over time against the baseline, with
intervals, newest first, the best marked, the failed ones with their error; read from the
``checkpoints`` and ``evaluations`` tables."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from pickeval.lake.results import read_result
from pickeval.metrics.multiple import holm_adjust
from pickeval.reports.content import Report, Section, Table
from pickeval.reports.figures import leaderboard_figure
from pickeval.reports.numbers import interval, num, p_value, signed
from pickeval.reports.stored import RunRows, read_runs
from pickeval.reports.verdict import VERDICT_LEVEL

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.lake import Lake
    from pickeval.reports.stored import Stored

__all__ = ["best_checkpoint", "leaderboard_report", "newest_records"]


def newest_records(lake: Lake) -> list[dict[str, Any]]:
    """The newest row of every checkpoint of the ``checkpoints`` table, newest checkpoint first."""
    rows = read_result(lake, "checkpoints").to_pylist()
    newest: dict[str, dict[str, Any]] = {}
    for row in sorted(rows, key=lambda r: r["recorded_at"]):
        newest[row["checkpoint_id"]] = row
    return sorted(newest.values(), key=lambda r: (r["created"], r["path"]), reverse=True)


_RULE = f"DeLong's paired test, Holm-corrected over the checkpoints evaluated, level {VERDICT_LEVEL:g}"


def best_checkpoint(
    entries: Sequence[tuple[dict[str, Any], RunRows | None, Stored | None]],
) -> tuple[int | None, str]:
    """The entry marked best, and the sentence that says why (or why none is): a checkpoint is best
    only when it is significantly better than the baseline, and then the one of highest AUC."""
    tested = []
    for k, (r, run, auc) in enumerate(entries):
        if run is None or auc is None or auc.value is None:
            continue
        p = run.value(r["model_id"], "delong_p", method="delong_paired")
        diff = run.value(r["model_id"], "auc_difference", method="delong_paired")
        if p is not None and diff is not None and math.isfinite(p):
            tested.append((k, p, diff, auc.value))
    if not tested:
        return None, ""
    adjusted = holm_adjust([t[1] for t in tested])
    better = [
        (t[3], t[0])
        for t, q in zip(tested, adjusted.tolist(), strict=True)
        if q <= VERDICT_LEVEL and t[2] > 0
    ]
    worse = sum(1 for t, q in zip(tested, adjusted.tolist(), strict=True) if q <= VERDICT_LEVEL and t[2] < 0)
    n = len(tested)
    if better:
        line = f"{len(better)} of {n} checkpoints significantly better than the baseline ({_RULE})"
        return max(better)[1], line
    line = f"No checkpoint is distinguishable from the baseline as better ({_RULE}, {n} compared)"
    if worse:
        line += f"; {worse} significantly worse"
    return None, line


def leaderboard_report(lake: Lake) -> Report:
    records = newest_records(lake)
    runs = read_runs(lake, {r["run_id"] for r in records if r["status"] == "evaluated" and r["run_id"]})
    entries = []
    for r in records:
        run = runs.get(r["run_id"] or "")
        auc = run.get(r["model_id"], "auc", method="scene_bootstrap") if run else None
        entries.append((r, run, auc))
    best, verdict_line = best_checkpoint(entries)
    table_rows, flags, points = [], [], []
    baseline_names = set()
    for k, (r, run, auc) in enumerate(entries):
        short = (r["name"] or "?") + " " + r["checkpoint_id"][:8]
        created = f"{r['created']:%Y-%m-%d %H:%M}"
        if run is None or auc is None:
            table_rows.append(
                (created, short, r["kind"] or "", r["status"], "", "", "", "", "", "", "", r["error"] or "")
            )
            flags.append("failed" if r["status"] == "failed" else "")
            continue
        base = run.get(run.baseline_id, "auc", method="scene_bootstrap")
        diff = run.get(r["model_id"], "auc_difference", method="scene_bootstrap_paired")
        p = run.value(r["model_id"], "delong_p", method="delong_paired")
        baseline_names.add(run.names.get(run.baseline_id, run.baseline_id))
        table_rows.append(
            (
                created,
                short + (" ★ best" if k == best else ""),
                r["kind"] or "",
                r["status"],
                num(auc.value),
                interval(auc.low, auc.high),
                num(base.value if base else None),
                signed(diff.value if diff else None),
                interval(diff.low, diff.high, style="signed") if diff else "n/a",
                p_value(p),
                str(auc.n),
                f"run {run.run_id}",
            )
        )
        flags.append("best" if k == best else "")
        points.append(
            (
                short,
                auc.value or 0.0,
                auc.low or 0.0,
                auc.high or 0.0,
                base.value if base else None,
                k == best,
            )
        )
    table = Table(
        "Checkpoints, newest first",
        (
            "created",
            "checkpoint",
            "kind",
            "status",
            "AUC",
            "95% (scene bootstrap)",
            "baseline AUC",
            "ΔAUC vs baseline",
            "95% (paired bootstrap)",
            "p (DeLong)",
            "test picks",
            "run / error",
        ),
        tuple(table_rows),
        flags=tuple(flags),
        note="Each checkpoint is evaluated once on the test picks of the split, beside the baseline on the "
        f"same picks; ★ marks the highest AUC among the checkpoints better than the baseline ({_RULE}). "
        "Failed checkpoints keep their error until a changed file gives them a new id.",
    )
    figure = leaderboard_figure(list(reversed(points)))
    evaluated = sum(1 for r in records if r["status"] == "evaluated")
    failed = sum(1 for r in records if r["status"] == "failed")
    versus = ", ".join(sorted(baseline_names)) or "the baseline"
    subtitle = f"{len(records)} checkpoints in {lake.path} ({evaluated} evaluated, {failed} failed)"
    subtitle += f" against {versus}."
    headline: tuple[str, ...] = ()
    if best is not None:
        top = table_rows[best]
        headline = (
            f"best: {top[1].replace(' ★ best', '')}, AUC {top[4]} (95% {top[5]}), ΔAUC {top[7]} "
            f"(p {top[9]}; {verdict_line})",
        )
    elif verdict_line:
        headline = (verdict_line,)
    section = Section("Leaderboard", tables=(table,), figures=(figure,) if figure else ())
    return Report("Checkpoint leaderboard", subtitle, (section,), headline=headline)
