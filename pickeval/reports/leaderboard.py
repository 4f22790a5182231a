"""The leaderboard of the checkpoint registry: every checkpoint over time against the baseline, with
intervals, newest first, the best marked, the failed ones with their error; read from the
``checkpoints`` and ``evaluations`` tables.

Numbers on different test picks are not comparable (a split extended after the lake grew gives the
same weights another AUC): every evaluated row names its test set, and only the rows on the current
one (the frozen test set of the split now) are compared and starred; a row on another is shown under
its own test set."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import pyarrow as pa

from pickeval.lake.parquet import open_file
from pickeval.metrics.multiple import holm_adjust
from pickeval.reports.content import Report, Section, Table
from pickeval.reports.figures import leaderboard_figure
from pickeval.reports.numbers import interval, num, p_value, signed
from pickeval.reports.stored import RunRows, read_runs
from pickeval.reports.verdict import VERDICT_LEVEL
from pickeval.schemas.results import CHECKPOINTS

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.lake import Lake
    from pickeval.reports.stored import Stored

__all__ = ["best_checkpoint", "leaderboard_report", "listed_records", "newest_records", "test_set_label"]

# Columns the registry gained after its first files were written: older files read them as null (their
# rows name no test set, so they are compared with none and a pass evaluates them again).
_ADDED = ("test_set", "test_picks")
_OLDER = pa.schema([f for f in CHECKPOINTS if f.name not in _ADDED])


def _has_added(path: Path) -> bool:
    return set(_ADDED) <= set(open_file(path).schema_arrow.names)


def newest_records(lake: Lake) -> list[dict[str, Any]]:
    """The newest row of every checkpoint of the ``checkpoints`` table, newest checkpoint first."""
    current = lake.table("checkpoints", schema=CHECKPOINTS, files=_has_added)
    older = lake.table("checkpoints", schema=_OLDER, files=lambda path: not _has_added(path))
    rows = current.to_pylist() + [dict.fromkeys(_ADDED) | row for row in older.to_pylist()]
    newest: dict[str, dict[str, Any]] = {}
    for row in sorted(rows, key=lambda r: r["recorded_at"]):
        newest[row["checkpoint_id"]] = row
    return sorted(newest.values(), key=lambda r: (r["created"], r["path"]), reverse=True)


_RULE = f"DeLong's paired test, Holm-corrected over the checkpoints evaluated, level {VERDICT_LEVEL:g}"


def listed_records(lake: Lake) -> list[dict[str, Any]]:
    """The records the leaderboard lists: the newest of every checkpoint, less a failure that a later
    record of the same folder superseded (a half-copied checkpoint failed, then the whole copy under
    its own id): the failure of content no folder holds any more is history, not a standing."""
    records = newest_records(lake)
    latest: dict[str, Any] = {}
    for r in records:
        latest[r["path"]] = max(latest.get(r["path"], r["recorded_at"]), r["recorded_at"])
    return [r for r in records if r["status"] != "failed" or r["recorded_at"] >= latest[r["path"]]]


def test_set_label(digest: str | None, picks: int | None) -> str:
    """``68 picks (1a2b3c4d)``: a test set as a row shows it ('' when none was recorded)."""
    return f"{picks or 0} picks ({digest[:8]})" if digest else ""


def current_test_set(records: Sequence[dict[str, Any]]) -> str | None:
    """The test set of the newest evaluated record: the one compared when the caller names none."""
    evaluated = [r for r in records if r["status"] == "evaluated" and r.get("test_set")]
    return str(max(evaluated, key=lambda r: r["recorded_at"])["test_set"]) if evaluated else None


def best_checkpoint(
    entries: Sequence[tuple[dict[str, Any], RunRows | None, Stored | None]],
    *,
    test_set: str | None = None,
) -> tuple[int | None, str]:
    """The entry marked best, and the sentence that says why (or why none is): a checkpoint is best
    only when it is significantly better than the baseline, and then the one of highest AUC. With
    ``test_set``, only the entries evaluated on that test set are compared."""
    tested = []
    for k, (r, run, auc) in enumerate(entries):
        if run is None or auc is None or auc.value is None:
            continue
        if test_set is not None and r.get("test_set") != test_set:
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


def leaderboard_report(lake: Lake, *, test_set: str | None = None) -> Report:
    """The leaderboard; ``test_set`` (a `pick_set_digest`) is the set compared, by default the one of
    the newest evaluated record."""
    records = listed_records(lake)
    test_set = test_set if test_set is not None else current_test_set(records)
    runs = read_runs(lake, {r["run_id"] for r in records if r["status"] == "evaluated" and r["run_id"]})
    entries = []
    for r in records:
        run = runs.get(r["run_id"] or "")
        auc = run.get(r["model_id"], "auc", method="scene_bootstrap") if run else None
        entries.append((r, run, auc))
    best, verdict_line = best_checkpoint(entries, test_set=test_set)
    table_rows, flags, points = [], [], []
    baseline_names = set()
    other = 0
    for k, (r, run, auc) in enumerate(entries):
        short = (r["name"] or "?") + " " + r["checkpoint_id"][:8]
        created = f"{r['created']:%Y-%m-%d %H:%M}"
        if run is None or auc is None:
            gone = "its stored evaluation is missing; the next reeval pass evaluates it again"
            why = r["error"] or (gone if r["status"] == "evaluated" else "")
            table_rows.append((created, short, r["kind"] or "", r["status"], "", "", "", "", "", "", "", why))
            flags.append("failed" if r["status"] == "failed" else "")
            continue
        here = test_set is None or r.get("test_set") == test_set
        picks = test_set_label(r.get("test_set"), r.get("test_picks")) or str(auc.n)
        if not here:
            other += 1
            picks += ", another test set: not compared"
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
                picks,
                f"run {run.run_id}",
            )
        )
        flags.append("best" if k == best else "")
        if not here:
            continue  # the figure compares, so it holds the rows on the current test set only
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
            "test set",
            "run / error",
        ),
        tuple(table_rows),
        flags=tuple(flags),
        note="Each checkpoint is evaluated on the test picks of the split, beside the baseline on the "
        "same picks, and again when those picks change (a split extended after the lake grew); ★ marks "
        f"the highest AUC among the checkpoints better than the baseline ({_RULE}) on the current test "
        "set. A row on another test set (a checkpoint no longer in the tree) is shown, never compared. "
        "Failed checkpoints keep their error until a changed file gives them a new id.",
    )
    figure = leaderboard_figure(list(reversed(points)))
    evaluated = sum(1 for r in records if r["status"] == "evaluated")
    failed = sum(1 for r in records if r["status"] == "failed")
    versus = ", ".join(sorted(baseline_names)) or "the baseline"
    subtitle = f"{len(records)} checkpoints in {lake.path} ({evaluated} evaluated, {failed} failed)"
    subtitle += f" against {versus}"
    subtitle += f", compared on the test set {test_set[:8]}." if test_set else "."
    if other:
        subtitle += f" {other} evaluated on another test set, shown but not compared."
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
