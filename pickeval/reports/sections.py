"""The sections of a comparison report drawn from the stored rows of one evaluation run: the model
table, the curves, the confusion matrices at the operating point and the failure breakdown."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from pickeval.reports import figures
from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import count, interval, num, p_value, percent, signed

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.reports.scores import RunScores
    from pickeval.reports.stored import RunRows, Stored

__all__ = [
    "MIN_FAILURES_FOR_INTERVAL",
    "OPERATING_POINT",
    "breakdown_section",
    "confusion_section",
    "curves_section",
    "model_section",
    "operating_acceptance",
]

OPERATING_POINT = "at_baseline_acceptance"
MIN_FAILURES_FOR_INTERVAL = 10
"""Below this many failures of a code (model and baseline together) the relative change is chance:
the table says "too few" instead (the rule of the terminal summary)."""


def operating_acceptance(rows: RunRows) -> float:
    """The baseline's operating acceptance rate of the run."""
    value = rows.value(rows.baseline_id, f"{OPERATING_POINT}.acceptance")
    return 0.8 if value is None else value


def model_section(rows: RunRows, models: Sequence[str]) -> Section:
    table_rows = []
    for mid in models:
        boot = rows.get(mid, "auc", method="scene_bootstrap")
        d = rows.get(mid, "auc", method="delong")
        diff = rows.get(mid, "auc_difference", method="scene_bootstrap_paired")
        is_base = mid == rows.baseline_id
        table_rows.append(
            (
                rows.names[mid] + (" (baseline)" if is_base else ""),
                num(d.value if d else None),
                interval(boot.low, boot.high) if boot else "n/a",
                interval(d.low, d.high) if d else "n/a",
                num(rows.value(mid, "average_precision")),
                num(rows.value(mid, "brier")),
                num(rows.value(mid, "ece")),
                "" if is_base else signed(diff.value if diff else None),
                "" if is_base else (interval(diff.low, diff.high, style="signed") if diff else "n/a"),
                "" if is_base else p_value(rows.value(mid, "delong_p", method="delong_paired")),
            )
        )
    base = rows.get(rows.baseline_id, "auc", method="delong")
    picks = f"{base.n} picks ({base.n_success} successes, {base.n_failure} failures)" if base else ""
    table = Table(
        "Models",
        (
            "model",
            "AUC",
            "AUC 95% (scene bootstrap)",
            "AUC 95% (DeLong)",
            "PR AUC",
            "Brier",
            "ECE",
            "ΔAUC vs baseline",
            "ΔAUC 95% (paired bootstrap)",
            "p (DeLong)",
        ),
        tuple(table_rows),
        note="PR AUC is average precision with success as the positive class (the figure below takes the "
        "failure as positive); Brier and ECE (10 uniform bins) only for models that output probabilities.",
    )
    return Section("Models", paragraphs=(f"Evaluated on {picks}.",) if picks else (), tables=(table,))


def curves_section(rows: RunRows, models: Sequence[str], scores: RunScores | None = None) -> Section:
    """ROC, precision-recall for failures, score histograms and calibration (the last two from the
    stored scores of the run's picks, left out when they cannot be read)."""
    drawn = [
        figures.roc_figure(rows, models),
        figures.failure_pr_figure(rows, models, scores),
        figures.histogram_figure(rows, models, scores),
        figures.calibration_figure(rows, models, scores),
    ]
    paragraphs: tuple[str, ...] = ()
    if scores is None:
        paragraphs = (
            "Score histograms and calibration need the stored scores of the run's picks, which "
            "the predictions table no longer gives; they are left out.",
        )
    return Section("Curves", paragraphs=paragraphs, figures=tuple(f for f in drawn if f is not None))


def confusion_section(rows: RunRows, models: Sequence[str]) -> Section:
    acceptance = operating_acceptance(rows)
    table_rows = []
    for mid in models:

        def value(quantity: str, model_id: str = mid) -> float | None:
            return rows.value(model_id, f"{OPERATING_POINT}.{quantity}")

        table_rows.append(
            (
                rows.names[mid],
                num(value("threshold"), 4),
                percent(value("acceptance")),
                count(value("tp")),
                count(value("fp")),
                count(value("tn")),
                count(value("fn")),
                percent(value("failure_rate")),
            )
        )
    table = Table(
        f"Confusion at the operating point ({percent(acceptance, 0)} acceptance)",
        ("model", "threshold", "accepted", "TP", "FP", "TN", "FN", "failures among accepted"),
        tuple(table_rows),
        note="Each model accepts its top picks at the baseline's operating acceptance; TP = successes "
        "accepted, FP = failures accepted.",
    )
    return Section(
        "Operating point",
        tables=(table,),
        figures=(figures.confusion_figure(rows, models, point=OPERATING_POINT),),
    )


def failure_codes(rows: RunRows) -> list[str]:
    prefix = "failure_rate_change."
    found = {
        m[len(prefix) :]
        for mid in rows.model_ids
        for m in rows.metrics(mid, "acceptance")
        if m.startswith(prefix)
    }
    order = ("multipick", "mispick", "amnesty", "drop_in_tote", "no_pick", "damage")
    return [c for c in order if c in found] + sorted(found - set(order))


def grid_value(rows: RunRows, acceptance: float) -> str:
    values = rows.slice_values("acceptance")
    return min(values, key=lambda v: abs(float(v) - acceptance)) if values else ""


@dataclass(frozen=True)
class CodeAt:
    """One failure code at one acceptance rate: counts, rates and the change against the baseline."""

    model_n: int
    base_n: int
    model_rate: Stored | None
    base_rate: Stored | None
    change: Stored | None

    @property
    def few(self) -> bool:
        return self.model_n + self.base_n < MIN_FAILURES_FOR_INTERVAL

    def change_text(self) -> str:
        if self.few:
            return f"too few ({self.model_n + self.base_n})"
        c = self.change
        return (
            "n/a"
            if c is None
            else f"{percent(c.value, 0, sign=True)} ({interval(c.low, c.high, style='percent')})"
        )


def code_at(rows: RunRows, mid: str, code: str, at: str) -> CodeAt:
    where = {"slice_column": "acceptance", "slice_value": at}
    base = rows.baseline_id
    first = rows.get(mid, "auc", method="delong")
    n_picks = first.n if first else 0
    # Counts from rates: share accepted x picks x rate among accepted (the terminal summary's rule).
    accepted_model = (rows.value(mid, "realised_acceptance", **where) or 0.0) * n_picks
    accepted_base = (rows.value(base, "realised_acceptance", **where) or 0.0) * n_picks
    model_rate = rows.get(mid, f"failure_rate.{code}", **where)
    base_rate = rows.get(base, f"failure_rate.{code}", **where)
    return CodeAt(
        round((model_rate.value or 0.0) * accepted_model) if model_rate else 0,
        round((base_rate.value or 0.0) * accepted_base) if base_rate else 0,
        model_rate,
        base_rate,
        rows.get(mid, f"failure_rate_change.{code}", **where),
    )


def _operating_table(rows: RunRows, mid: str, codes: Sequence[str], at: str, acceptance: float) -> Table:
    base = rows.baseline_id
    table_rows, few, flags = [], [], []
    for code in codes:
        c = code_at(rows, mid, code, at)
        if c.few:
            few.append(f"{code} {c.model_n} vs {c.base_n}")
            continue
        m, b = c.model_rate, c.base_rate
        table_rows.append(
            (
                code,
                f"{c.model_n} ({percent(m.value if m else None, 2)})",
                interval(m.low, m.high, style="rate", digits=4) if m else "n/a",
                f"{c.base_n} ({percent(b.value if b else None, 2)})",
                percent(c.change.value if c.change else None, 0, sign=True),
                interval(c.change.low, c.change.high, style="percent") if c.change else "n/a",
            )
        )
        flags.append("")
    if few:
        # One line for the codes too rare to compare: a row each would be a screen of "too few".
        table_rows.append((f"too few ({len(few)})", "", "", "", "", "; ".join(few)))
        flags.append("small")
    return Table(
        f"Failures among accepted picks at {percent(float(at) if at else acceptance, 0)} acceptance: "
        f"{rows.names[mid]} vs {rows.names[base]}",
        ("failure", rows.names[mid], "95% interval", rows.names[base], "relative change", "95% interval"),
        tuple(table_rows),
        flags=tuple(flags),
        note=f"Codes with fewer than {MIN_FAILURES_FOR_INTERVAL} accepted failures (model and baseline "
        "together) share the last line, with the counts of each (model vs baseline).",
    )


def _change_grid(rows: RunRows, mid: str, codes: Sequence[str]) -> Table:
    values = rows.slice_values("acceptance")
    grid = {(v, code): code_at(rows, mid, code, v) for v in values for code in codes}
    kept = [code for code in codes if any(not grid[(v, code)].few for v in values)]
    rare = [code for code in codes if code not in kept]
    table_rows, folded = [], []
    for value in values:
        if kept and any(not grid[(value, code)].few for code in kept):
            cells = [grid[(value, code)].change_text() for code in kept]
            table_rows.append((percent(float(value), 0), *cells))
        else:
            folded.append(percent(float(value), 0))
    flags = [""] * len(table_rows)
    if folded:
        span = folded[0] if len(folded) == 1 else f"{folded[0]} to {folded[-1]} ({len(folded)} rates)"
        cells = ["too few"] * len(kept) if kept else ["too few for every code"]
        table_rows.append((span, *cells))
        flags.append("small")
    note = (
        f"Change (95% scene-bootstrap interval); 'too few' where model and baseline together have fewer "
        f"than {MIN_FAILURES_FOR_INTERVAL} such failures among accepted picks."
    )
    if rare:
        most = max(grid[(v, code)].model_n + grid[(v, code)].base_n for v in values for code in rare)
        note += f" Too few at every rate (at most {most} failures), left out: {', '.join(rare)}."
    return Table(
        f"Relative change in failures against {rows.names[rows.baseline_id]} across acceptance rates: "
        f"{rows.names[mid]}",
        ("acceptance", *kept) if kept else ("acceptance", "change"),
        tuple(table_rows),
        flags=tuple(flags),
        note=note,
    )


def breakdown_section(rows: RunRows, models: Sequence[str]) -> Section | None:
    compared = [m for m in models if m != rows.baseline_id]
    codes = failure_codes(rows)
    if not compared or not codes:
        return None
    acceptance = operating_acceptance(rows)
    at = grid_value(rows, acceptance)
    base = rows.baseline_id
    tables = [_operating_table(rows, mid, codes, at, acceptance) for mid in compared]
    grid_rows = []
    for value in rows.slice_values("acceptance"):
        where = {"slice_column": "acceptance", "slice_value": value}
        cells = [percent(float(value), 0), percent(rows.value(base, "failure_rate.all", **where), 2)]
        cells += [percent(rows.value(mid, "failure_rate.all", **where), 2) for mid in compared]
        grid_rows.append(tuple(cells))
    tables.append(
        Table(
            "Failure rate among accepted picks across acceptance rates",
            ("acceptance", rows.names[base], *(rows.names[m] for m in compared)),
            tuple(grid_rows),
        )
    )
    tables += [_change_grid(rows, mid, codes) for mid in compared]
    enough = {
        (mid, code, value)
        for mid in compared
        for code in codes
        for value in rows.slice_values("acceptance")
        if not code_at(rows, mid, code, value).few
    }
    figure = figures.breakdown_figure(rows, models, codes, acceptance, enough=enough)
    paragraphs = [
        "The offline reading of a deployment table: at the same acceptance rate, which failures "
        "each model lets through compared with the baseline (a relative change of -40% reads 40% fewer).",
    ]
    if figure is None:
        paragraphs.append(
            f"No failure code reaches {MIN_FAILURES_FOR_INTERVAL} accepted failures (model and baseline "
            "together) at any acceptance rate, so no relative change is drawn."
        )
    return Section(
        "Failure breakdown",
        paragraphs=tuple(paragraphs),
        tables=tuple(tables),
        figures=(figure,) if figure is not None else (),
    )
