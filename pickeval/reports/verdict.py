"""The verdict of a comparison, in words: per model against the baseline, better, worse or not
distinguishable (DeLong's paired test, Holm-corrected for the number of models compared), the AUC
difference with its interval, what the model does at the operating point, and how large a difference
the test set could have detected (the power of the comparison, as pROC's ``power.roc.test`` computes
it from DeLong's variances).

Everything is read from the stored rows of the run; the power is a formula of stored variances and
counts, not a new evaluation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.multiple import holm_adjust
from pickeval.metrics.power import PairVariance, detectable_difference, paired_power
from pickeval.reports.content import Section, Table
from pickeval.reports.numbers import count, num, p_value, percent, signed, span
from pickeval.reports.sections import (
    MIN_FAILURES_FOR_INTERVAL,
    OPERATING_POINT,
    code_at,
    grid_value,
    operating_acceptance,
)

if TYPE_CHECKING:
    from collections.abc import Sequence

    from pickeval.reports.stored import RunRows

__all__ = [
    "HEADLINE_CODES",
    "TARGET_POWER",
    "VERDICT_LEVEL",
    "Verdict",
    "verdict_section",
    "verdicts",
]

VERDICT_LEVEL = 0.05
"""The family-wise level of every verdict: two-sided, over all models compared with the baseline."""
TARGET_POWER = 0.8
"""The power at which the report states the smallest detectable difference."""
HEADLINE_CODES = ("multipick", "mispick", "amnesty")
"""The failure codes of the first screen: the ones a deployment is judged by."""
TEST_NAME = "DeLong's paired test"
BOOTSTRAP_NAME = "paired scene bootstrap"


@dataclass(frozen=True)
class Verdict:
    """One model against the baseline, as the first screen says it."""

    model_id: str
    word: str  # "better", "worse", "not distinguishable" or "not tested"
    difference: float | None
    low: float | None  # the paired scene-bootstrap interval of the difference
    high: float | None
    p: float | None  # DeLong's paired p-value
    p_holm: float | None  # Holm-adjusted over the models compared
    detectable: float | None  # smallest |ΔAUC| seen with TARGET_POWER at the level of the verdict
    power: float | None  # power of the comparison for the observed difference
    n_compared: int


def _pair_variance(rows: RunRows, mid: str) -> PairVariance | None:
    base = rows.get(rows.baseline_id, "auc_variance", method="delong")
    model = rows.get(mid, "auc_variance", method="delong")
    diff = rows.get(mid, "auc_difference_variance", method="delong_paired")
    if base is None or model is None or diff is None:
        return None
    if base.value is None or model.value is None or diff.value is None or diff.value <= 0.0:
        return None
    covariance = (base.value + model.value - diff.value) / 2.0
    return PairVariance(base.value, model.value, covariance, n_cases=max(base.n_failure, 1))


def verdicts(rows: RunRows, models: Sequence[str], *, level: float = VERDICT_LEVEL) -> list[Verdict]:
    """The verdict of each model of ``models`` other than the baseline, Holm-corrected over them."""
    compared = [m for m in models if m != rows.baseline_id]
    p_values = [rows.value(m, "delong_p", method="delong_paired") for m in compared]
    tested = [k for k, p in enumerate(p_values) if p is not None and math.isfinite(p)]
    adjusted: dict[int, float] = {}
    if tested:
        values = holm_adjust(np.array([p_values[k] for k in tested], np.float64), n_tests=len(compared))
        adjusted = dict(zip(tested, values.tolist(), strict=True))
    found = []
    # The level of the first Holm step (the strictest a model may face): what "detectable" promises.
    strictest = level / max(len(compared), 1)
    for k, mid in enumerate(compared):
        delong_diff = rows.value(mid, "auc_difference", method="delong_paired")
        boot = rows.get(mid, "auc_difference", method="scene_bootstrap_paired")
        p_holm = adjusted.get(k)
        if p_holm is None or delong_diff is None:
            word = "not tested"
        elif p_holm <= level:
            word = "better" if delong_diff > 0 else "worse"
        else:
            word = "not distinguishable"
        variance = _pair_variance(rows, mid)
        detectable = power = None
        if variance is not None:
            detectable = detectable_difference(variance, sig_level=strictest, power=TARGET_POWER)
            if delong_diff is not None:
                power = paired_power(delong_diff, variance, sig_level=strictest)
        found.append(
            Verdict(
                model_id=mid,
                word=word,
                difference=delong_diff,
                low=boot.low if boot else None,
                high=boot.high if boot else None,
                p=p_values[k],
                p_holm=p_holm,
                detectable=detectable,
                power=power,
                n_compared=len(compared),
            )
        )
    return found


def _difference(value: float | None) -> str:
    """Two decimals (0.12, 0.50), and two significant digits below 0.01 (0.0033, where a pair of
    near-identical scores allows it)."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:.2f}" if value >= 0.01 else f"{value:.2g}"


def _level_text(n_compared: int, level: float) -> str:
    corrected = f", Holm-corrected over {n_compared} models" if n_compared > 1 else ""
    return f"{TEST_NAME}{corrected}, level {level:g}"


def _head(rows: RunRows, verdict: Verdict) -> str:
    name, base = rows.names[verdict.model_id], rows.names[rows.baseline_id]
    if verdict.word == "not distinguishable":
        return f"{name} is not distinguishable from {base}"
    if verdict.word == "not tested":
        return f"{name} was not tested against {base}"
    return f"{name} is {verdict.word} than {base}"


def verdict_sentence(rows: RunRows, verdict: Verdict) -> str:
    """``shallow is better than picker: ΔAUC +0.050 (95% paired scene bootstrap +0.010 to +0.090),
    p 0.004 (Holm 0.012)``: the interval is named, since the terminal's verdict gives DeLong's for the
    same difference and two unnamed 95% intervals of one ΔAUC read as a contradiction."""
    p = f"p {p_value(verdict.p)}"
    if verdict.n_compared > 1:
        p += f" (Holm {p_value(verdict.p_holm)})"
    return (
        f"{_head(rows, verdict)}: ΔAUC {signed(verdict.difference)} "
        f"(95% {BOOTSTRAP_NAME} {span(signed(verdict.low), signed(verdict.high))}), {p}"
    )


def power_sentence(rows: RunRows, found: Sequence[Verdict], *, level: float = VERDICT_LEVEL) -> str:
    """``with 18 test failures only an AUC difference above 0.12 would be seen 80 % of the time``."""
    base = rows.get(rows.baseline_id, "auc", method="delong")
    failures, successes = (base.n_failure, base.n_success) if base else (0, 0)
    known = [v for v in found if v.detectable is not None]
    if not known:
        return (
            "The power of the comparison cannot be stated: this run stores no DeLong variances "
            "(evaluated by an older pickeval); run `pickeval evaluate` again."
        )
    smallest = min(known, key=lambda v: v.detectable or 0.0)
    largest = max(known, key=lambda v: v.detectable or 0.0)
    if len(known) == 1 or _difference(smallest.detectable) == _difference(largest.detectable):
        above = _difference(smallest.detectable)
    else:
        above = (
            f"{_difference(smallest.detectable)} ({rows.names[smallest.model_id]}) to "
            f"{_difference(largest.detectable)} ({rows.names[largest.model_id]})"
        )
    strictest = level / max(found[0].n_compared, 1)
    return (
        f"With {failures} test failures ({successes} successes), only an AUC difference above {above} "
        f"would be seen {TARGET_POWER:.0%} of the time (two-sided level {strictest:.3g}; Obuchowski & "
        "McClish's formula with DeLong's variances, as pROC's power.roc.test)."
    )


def _change(model_n: float, base_n: float) -> str:
    return "n/a" if base_n <= 0 else percent((model_n - base_n) / base_n, 0, sign=True)


def failures_accepted(rows: RunRows, mid: str) -> str:
    """``25 vs 20 (+25%)``: failures accepted at the operating point by the model and the baseline.
    Under MIN_FAILURES_FOR_INTERVAL together, ``5 vs 4 (too few to tell)``: the rule of the failure
    codes, since a relative change of a handful of failures is noise printed as a percentage."""
    model_fp = rows.value(mid, f"{OPERATING_POINT}.fp")
    base_fp = rows.value(rows.baseline_id, f"{OPERATING_POINT}.fp")
    text = f"{count(model_fp)} vs {count(base_fp)}"
    if model_fp is not None and base_fp is not None:
        if model_fp + base_fp < MIN_FAILURES_FOR_INTERVAL:
            text += " (too few to tell)"
        else:
            text += f" ({_change(model_fp, base_fp)})"
    return text


def code_change(rows: RunRows, mid: str, code: str) -> str:
    """The relative change of ``code`` among accepted picks at the operating point, with its
    interval; "none" where neither model accepts one, "too few to tell" under the run's minimum."""
    c = code_at(rows, mid, code, grid_value(rows, operating_acceptance(rows)))
    if c.model_n + c.base_n == 0:
        return "none"
    if c.few:
        return f"too few to tell ({c.model_n} vs {c.base_n})"
    if c.change is None or c.change.value is None:
        return "n/a"
    change = c.change
    band = span(percent(change.low, 0, sign=True), percent(change.high, 0, sign=True))
    return f"{percent(change.value, 0, sign=True)} (95% {band})"


def operating_sentence(rows: RunRows, mid: str) -> str:
    """Failures accepted at the operating point, and the change of each headline failure code."""
    parts = ", ".join(f"{code} {code_change(rows, mid, code)}" for code in HEADLINE_CODES)
    return (
        f"at {percent(operating_acceptance(rows), 0)} acceptance, failures accepted "
        f"{failures_accepted(rows, mid)}; {parts}"
    )


def verdict_lines(rows: RunRows, models: Sequence[str], *, level: float = VERDICT_LEVEL) -> list[str]:
    """The first screen in a few lines: the rule, one verdict per model with its operating point,
    and the power of the comparison."""
    found = verdicts(rows, models, level=level)
    if not found:
        return []
    rule = _level_text(found[0].n_compared, level)
    if all(v.word == "not distinguishable" for v in found):
        first = f"No model is distinguishable from the baseline {rows.names[rows.baseline_id]} ({rule})."
    else:
        first = f"Against the baseline {rows.names[rows.baseline_id]} ({rule}):"
    lines = [first]
    lines += [f"{verdict_sentence(rows, v)}; {operating_sentence(rows, v.model_id)}." for v in found]
    lines.append(power_sentence(rows, found, level=level))
    return lines


def verdict_section(rows: RunRows, models: Sequence[str], *, level: float = VERDICT_LEVEL) -> Section | None:
    """The report's first section: per model, the verdict and what it rests on, in one table."""
    found = verdicts(rows, models, level=level)
    if not found:
        return None
    table_rows, flags = [], []
    for v in found:
        table_rows.append(
            (
                rows.names[v.model_id],
                v.word,
                signed(v.difference),
                span(signed(v.low), signed(v.high)),
                p_value(v.p),
                p_value(v.p_holm),
                failures_accepted(rows, v.model_id),
                *(code_change(rows, v.model_id, code) for code in HEADLINE_CODES),
                num(v.detectable, 3),
                percent(v.power, 0),
            )
        )
        flags.append({"better": "best", "worse": "worse"}.get(v.word, ""))
    acceptance = percent(operating_acceptance(rows), 0)
    table = Table(
        f"Against {rows.names[rows.baseline_id]}",
        (
            "model",
            "verdict",
            "ΔAUC",
            "95% (paired scene bootstrap)",
            "p (DeLong)",
            "p (Holm)",
            f"failures accepted at {acceptance}",
            *HEADLINE_CODES,
            f"detectable ΔAUC ({TARGET_POWER:.0%} power)",
            "power for the observed ΔAUC",
        ),
        tuple(table_rows),
        flags=tuple(flags),
        note=f"Verdict: {_level_text(found[0].n_compared, level)} (family-wise, two-sided). Failure "
        f"codes: relative change among accepted picks at {acceptance} acceptance with its 95% "
        "scene-bootstrap interval. 'Detectable': the smallest AUC difference this test set would show "
        f"{TARGET_POWER:.0%} of the time at the level of the first Holm step (Obuchowski & McClish's "
        "formula with DeLong's variances, as pROC's "
        "power.roc.test).",
    )
    return Section("Verdict", tables=(table,))
