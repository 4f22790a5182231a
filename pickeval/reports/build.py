"""A comparison report from the ``evaluations`` table: find the stored evaluation run of the named
models against the baseline, then turn its rows into a `Report`.

A report never evaluates: without a stored run holding the models it refuses and names the
`pickeval evaluate` command to run. It applies the evaluation's overlap rule
(`pickeval.evaluate.overlap`) to the run it reports: a run in which a model was scored on picks it
learned from is reported only when the overlap is allowed, and then its headline says so first."""

from __future__ import annotations

from typing import TYPE_CHECKING

import pyarrow.compute as pc

from pickeval.engine import NULL_PROGRESS
from pickeval.errors import ConfigError, LakeError
from pickeval.evaluate import read_run
from pickeval.evaluate.overlap import Overlap, TrainTestOverlapError, overlap_warnings
from pickeval.evaluate.pinned import latest
from pickeval.evaluate.rows import OVERLAP, SETTING
from pickeval.evaluate.run import refuse_same_model_twice
from pickeval.lake import Lake
from pickeval.lake.results import read_result
from pickeval.reports.as_picker import as_picker_section
from pickeval.reports.cards import ModelCard, card_section, model_card
from pickeval.reports.content import Report, Section
from pickeval.reports.numbers import interval, num, p_value, signed, span
from pickeval.reports.scores import RunScores, read_run_scores
from pickeval.reports.sections import (
    breakdown_section,
    confusion_section,
    curves_section,
    model_section,
    operating_acceptance,
)
from pickeval.reports.slices import slice_section
from pickeval.reports.stored import RunRows
from pickeval.reports.summary import data_fingerprint, data_summary
from pickeval.reports.verdict import BOOTSTRAP_NAME, verdict_lines, verdict_section

if TYPE_CHECKING:
    from collections.abc import Sequence
    from pathlib import Path

    from pickeval.engine import Progress
__all__ = ["build_report", "find_run", "report_from_rows"]


def find_run(
    lake: Lake,
    model_ids: Sequence[str],
    baseline_id: str,
    *,
    split: str | None = None,
    role: str = "test",
    lake_version: int | None = None,
) -> str | None:
    """The stored run against ``baseline_id`` on ``role`` (of ``split``, when given; of the runs that
    read lake version ``lake_version``, when given) that holds every model of ``model_ids``: one
    holding exactly those models first (its numbers are the ones `pickeval evaluate` of them
    printed), then the newest holding more."""
    rows = read_result(lake, "evaluations", filter=pc.field("baseline_id") == baseline_id)
    rows = rows.filter(pc.field("role") == role)
    if lake_version is not None:
        rows = rows.filter(pc.field("lake_version") == lake_version)
    rows = rows.select(["run_id", "created_at", "model_id", "split"])
    runs: dict[str, tuple[object, set[str], str]] = {}
    for run_id, created, mid, run_split in zip(
        *(rows.column(c).to_pylist() for c in rows.column_names), strict=True
    ):
        entry = runs.setdefault(run_id, (created, set(), run_split or ""))
        entry[1].add(mid)
    wanted = {*model_ids, baseline_id}
    matching = [
        (members == wanted, str(created), run_id)
        for run_id, (created, members, run_split) in runs.items()
        if wanted <= members and (split is None or run_split == split)
    ]
    return max(matching)[2] if matching else None


def _evaluate_command(
    lake: Lake, models: Sequence[str | Path], baseline: str | Path, split: str | None, as_of: int | None
) -> str:
    parts = ["pickeval evaluate", f"--lake {lake.path}", "--models", *map(str, models)]
    if str(baseline) != "picker":
        parts.append(f"--baseline {baseline}")
    if split is not None:
        parts.append(f"--split {split}")
    if as_of is not None:
        parts.append(f"--as-of {as_of}")
    return " ".join(parts)


def _lake_line(rows: RunRows, data: Lake | None) -> str:
    """Which lake snapshot the run's numbers came from, and whether the data section shows it."""
    if rows.lake_version is None:
        return (
            " Lake version not recorded (a run of an older pickeval); the data section shows the latest lake."
        )
    if data is None or data.as_of != rows.lake_version:
        return (
            f" Lake version {rows.lake_version} (no longer readable: vacuumed); the data section shows the "
            "latest lake."
        )
    return f" Lake version {rows.lake_version}."


def _run_snapshot(store: Lake, version: int | None) -> Lake:
    """The lake as the run read it (its recorded version), else the latest (not recorded, or
    vacuumed since). Reading the snapshot opens its manifest file, which the commit after it
    removed: a vacuum deletes a removed file once its removal is older than the retention, so while
    that file is there, every data file the snapshot lists (removed later, if at all) is too."""
    if version is None:
        return store
    try:
        return Lake(store.path, as_of=version)
    except LakeError:
        return store


def _overlap_lines(rows: RunRows, cards: Sequence[ModelCard], *, allow_overlap: bool) -> tuple[str, ...]:
    """The run's stored training overlap, as the headline's first lines; `TrainTestOverlapError` when
    a model saw evaluated picks and ``allow_overlap`` is False."""
    overlaps, unchecked = [], []
    for card in cards:
        seen = rows.get(card.model_id, f"{OVERLAP}seen")
        if seen is None:
            if card.path:  # a checkpoint in a run of an older pickeval: nobody checked its overlap
                unchecked.append(card.name)
            continue
        known = seen.method != "unknown"
        overlaps.append(
            Overlap(
                card.model_id,
                card.name,
                rows.role or "all",
                seen.n,
                n_fitted=int(rows.value(card.model_id, f"{OVERLAP}fitted") or 0),
                n_early_stopping=int(rows.value(card.model_id, f"{OVERLAP}early_stopping") or 0),
                known=known,
            )
        )
    flagged = [o for o in overlaps if o.n_seen]
    if flagged and not allow_overlap:
        sentences = "; ".join(o.sentence() for o in flagged)
        msg = (
            f"evaluation run {rows.run_id}: {sentences}; report a run on a split it was not trained on, "
            "or pass --allow-overlap"
        )
        raise TrainTestOverlapError(msg, flagged)
    lines = overlap_warnings(overlaps)
    if unchecked:
        lines.append(
            f"run {rows.run_id} predates the training-overlap check: whether {', '.join(unchecked)} saw "
            "the evaluated picks in training is UNCHECKED; run `pickeval evaluate` again to check it"
        )
    return tuple(lines)


def _settings_line(rows: RunRows, models: Sequence[str]) -> str:
    """The settings and the picks every number of the run depends on, in words."""
    seed = rows.value(rows.baseline_id, f"{SETTING}seed")
    replicates = rows.value(rows.baseline_id, f"{SETTING}n_replicates")
    if seed is None or replicates is None:
        return " Bootstrap settings not stored (a run of an older pickeval)."
    line = f" Scene bootstrap: {int(replicates)} replicates, seed {int(seed)}."
    asked = rows.value(rows.baseline_id, "picks.asked")
    base = rows.get(rows.baseline_id, "auc", method="scene_bootstrap")
    if asked is not None and base is not None and base.n < asked:
        short = [
            f"{rows.names[m]} {int(scored)}"
            for m in models
            if (scored := rows.value(m, "picks.scored")) is not None and scored < asked
        ]
        line += (
            f" Every model is compared on the {base.n} of {int(asked)} picks all of them scored "
            f"(scored: {', '.join(short)})."
        )
    return line


def _display_names(cards: Sequence[ModelCard]) -> dict[str, str]:
    """Model names, with the start of the hash where two models share a name (two shallow ones)."""
    names = [c.name for c in cards]
    return {c.model_id: c.name if names.count(c.name) == 1 else f"{c.name} {c.model_id[:8]}" for c in cards}


def _headline(rows: RunRows, models: Sequence[str], overlap: Sequence[str] = ()) -> tuple[str, ...]:
    lines = []
    base = rows.get(rows.baseline_id, "auc", method="scene_bootstrap")
    for mid in models:
        boot = rows.get(mid, "auc", method="scene_bootstrap")
        line = f"{rows.names[mid]}: AUC {num(boot.value if boot else None)}"
        line += f" (95% scene bootstrap {interval(boot.low, boot.high)})" if boot else ""
        if mid == rows.baseline_id:
            line += " baseline"
        else:
            diff = rows.get(mid, "auc_difference", method="scene_bootstrap_paired")
            p = rows.value(mid, "delong_p", method="delong_paired")
            line += f", ΔAUC {signed(diff.value if diff else None)} vs {rows.names[rows.baseline_id]}"
            line += f" (95% {BOOTSTRAP_NAME} {span(signed(diff.low), signed(diff.high))})" if diff else ""
            line += f", DeLong p {p_value(p)}"
        lines.append(line)
    lines[:0] = verdict_lines(rows, models)
    if base is not None:
        lines.insert(0, f"{base.n} test picks ({base.n_success} successes, {base.n_failure} failures)")
    return (*overlap, *lines)


def report_from_rows(
    rows: RunRows,
    cards: Sequence[ModelCard],
    *,
    data: Section | None = None,
    fingerprint: str = "",
    title: str = "Model comparison",
    scores: RunScores | None = None,
    allow_overlap: bool = False,
    as_picker: Section | None = None,
    snapshot: Lake | None = None,
) -> Report:
    """The report of the stored rows of one run, for the models of ``cards`` (baseline included);
    ``scores``, the stored scores of the run's picks, for the figures that need one score a pick.
    `TrainTestOverlapError` when a model was scored on picks it learned from, unless ``allow_overlap``.
    ``snapshot``: the lake as ``data`` was read (the subtitle names its version against the run's)."""
    names = _display_names(cards)
    missing = [c.model_id for c in cards if c.model_id not in rows.names]
    if missing:
        msg = f"evaluation run {rows.run_id} holds no rows of model(s) {', '.join(missing)}"
        raise ConfigError(msg)
    overlap = _overlap_lines(rows, cards, allow_overlap=allow_overlap)
    rows.names.update(names)
    order = [rows.baseline_id] + [c.model_id for c in cards if c.model_id != rows.baseline_id]
    where = f"split {rows.split} / {rows.role}" if rows.split else "all picks"
    subtitle = (
        f"Evaluation run {rows.run_id} of {rows.created_at:%Y-%m-%d %H:%M} UTC on {where}; baseline "
        f"{rows.names[rows.baseline_id]}; operating acceptance {operating_acceptance(rows):.0%}."
        + _lake_line(rows, snapshot)
        + _settings_line(rows, order)
    )
    sections: list[Section | None] = [
        verdict_section(rows, order),
        data,
        model_section(rows, order),
        curves_section(rows, order, scores),
        confusion_section(rows, order),
        breakdown_section(rows, order),
        as_picker,
        slice_section(rows, order),
        card_section([next(c for c in cards if c.model_id == m) for m in order], rows.names, fingerprint),
    ]
    return Report(
        title, subtitle, tuple(s for s in sections if s is not None), headline=_headline(rows, order, overlap)
    )


def build_report(
    lake: Lake | Path | str,
    models: Sequence[str | Path],
    *,
    baseline: str | Path = "picker",
    split: str | None = None,
    role: str = "test",
    run_id: str | None = None,
    allow_overlap: bool = False,
    as_of: int | None = None,
    progress: Progress | None = None,
) -> Report:
    """The comparison report of ``models`` against ``baseline`` from a stored evaluation run
    (``run_id``, or the one `find_run` finds; with ``as_of``, one that read that lake version). It
    never evaluates: `ConfigError` naming the `pickeval evaluate` command when no stored run holds
    them all. The runs are read from the latest lake; the data section, the fingerprint and the
    run's picks from the snapshot the run read (its ``lake_version``). ``progress`` hears each step."""
    given = lake if isinstance(lake, Lake) else Lake(lake)
    as_of = given.as_of if as_of is None else as_of
    store = latest(given)  # where every run's rows are, whichever version it read
    base_card = model_card(baseline)
    named = [model_card(m) for m in models]
    refuse_same_model_twice([(str(ref), card.model_id) for ref, card in zip(models, named, strict=True)])
    cards = [base_card] + [c for c in named if c.model_id != base_card.model_id]
    if as_of is not None and given.as_of != as_of:
        Lake(store.path, as_of=as_of)  # a version the lake lacks is refused, naming the latest
    if run_id is None:
        ids = [c.model_id for c in cards]
        run_id = find_run(store, ids, base_card.model_id, split=split, role=role, lake_version=as_of)
    if run_id is None:
        where = f" on split {split!r} / {role}" if split is not None else f" on the {role} role"
        where += f" read at lake version {as_of}" if as_of is not None else ""
        command = _evaluate_command(store, models, baseline, split, as_of)
        msg = (
            f"{store.path}: no stored evaluation run holds {', '.join(c.name for c in cards)}{where}; "
            f"a report never evaluates: run `{command}` first"
        )
        raise ConfigError(msg)
    bar = progress if progress is not None else NULL_PROGRESS
    bar.start(2, f"report of run {run_id}")  # once the run is known: a refusal stays one line
    rows = RunRows(read_run(store, run_id))
    if as_of is not None and rows.lake_version != as_of:
        read = "no recorded version" if rows.lake_version is None else f"lake version {rows.lake_version}"
        msg = f"--run {run_id} --as-of {as_of}: the run read {read}; drop --as-of or give a run read at it"
        raise ConfigError(msg)
    data = _run_snapshot(store, rows.lake_version)
    scores = read_run_scores(data, rows, [c.model_id for c in cards], predictions=store)
    bar.advance(1, "stored rows and scores read")
    report = report_from_rows(
        rows,
        cards,
        data=data_summary(data),
        fingerprint=data_fingerprint(data.committed_sources()),
        scores=scores,
        allow_overlap=allow_overlap,
        as_picker=as_picker_section(store, [c.model_id for c in cards], _display_names(cards)),
        snapshot=data,
    )
    bar.advance(1, f"{len(report.figures)} figures drawn")
    bar.finish()
    return report
