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
from pickeval.reports.numbers import count, interval, num, p_value, percent, signed
from pickeval.reports.sections import OPERATING_POINT, code_at, grid_value, operating_acceptance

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


def _level_text(verdict: Verdict, level: float) -> str:
    corrected = f", Holm-corrected over {verdict.n_compared} models" if verdict.n_compared > 1 else ""
    return f"{TEST_NAME}{corrected}, level {level:g}"


def verdict_sentence(rows: RunRows, verdict: Verdict, *, level: float = VERDICT_LEVEL) -> str:
    """``shallow is better than picker: ΔAUC +0.05 (95% ...); DeLong's paired test p 0.004 ...``."""
    name, base = rows.names[verdict.model_id], rows.names[rows.baseline_id]
    if verdict.word == "not distinguishable":
        head = f"{name} is not distinguishable from {base}"
    elif verdict.word == "not tested":
        head = f"{name} was not tested against {base}"
    else:
        head = f"{name} is {verdict.word} than {base}"
    p = f"p {p_value(verdict.p)}"
    if verdict.n_compared > 1:
        p += f", Holm-adjusted {p_value(verdict.p_holm)}"
    return (
        f"{head}: ΔAUC {signed(verdict.difference)} (95% scene bootstrap "
        f"{interval(verdict.low, verdict.high, style='signed')}); {_level_text(verdict, level)}: {p}."
    )


def power_sentence(rows: RunRows, verdict: Verdict, *, level: float = VERDICT_LEVEL) -> str:
    """``with 18 test failures only an AUC difference above 0.12 would be seen 80 % of the time``."""
    base = rows.get(rows.baseline_id, "auc", method="delong")
    failures = base.n_failure if base else 0
    successes = base.n_success if base else 0
    if verdict.detectable is None:
        return (
            f"Power against {rows.names[verdict.model_id]}: this run stores no DeLong variances "
            "(evaluated by an older pickeval); run `pickeval evaluate` again to state it."
        )
    strictest = level / max(verdict.n_compared, 1)
    seen = f"{percent(verdict.power, 0)}" if verdict.power is not None else "n/a"
    return (
        f"With {failures} test failures ({successes} successes), only an AUC difference above "
        f"{num(verdict.detectable, 3)} between {rows.names[verdict.model_id]} and "
        f"{rows.names[rows.baseline_id]} would be seen {TARGET_POWER:.0%} of the time (level "
        f"{strictest:.3g}, two-sided; power as pROC's power.roc.test computes it from DeLong's variances); "
        f"the observed {signed(verdict.difference)} would be seen {seen} of the time."
    )


def _change(model_n: float, base_n: float) -> str:
    return "n/a" if base_n <= 0 else percent((model_n - base_n) / base_n, 0, sign=True)


def operating_sentence(rows: RunRows, mid: str) -> str:
    """Failures accepted at the operating point, and the change of each headline failure code."""
    acceptance = operating_acceptance(rows)
    base = rows.baseline_id
    model_fp = rows.value(mid, f"{OPERATING_POINT}.fp")
    base_fp = rows.value(base, f"{OPERATING_POINT}.fp")
    text = f"At {percent(acceptance, 0)} acceptance {rows.names[mid]} accepts {count(model_fp)} failures"
    text += f" against {count(base_fp)} for {rows.names[base]}"
    if model_fp is not None and base_fp is not None:
        text += f" ({_change(model_fp, base_fp)})"
    at = grid_value(rows, acceptance)
    parts = []
    for code in HEADLINE_CODES:
        c = code_at(rows, mid, code, at)
        if c.model_rate is None and c.base_rate is None:
            continue
        if c.few:
            parts.append(f"{code} too few to tell ({c.model_n + c.base_n} in all)")
        elif c.change is None or c.change.value is None:
            parts.append(f"{code} n/a")
        else:
            change = c.change
            parts.append(
                f"{code} {percent(change.value, 0, sign=True)} "
                f"(95% {interval(change.low, change.high, style='percent', digits=2)})"
            )
    return text + ("; " + ", ".join(parts) if parts else "") + "."


def verdict_lines(rows: RunRows, models: Sequence[str], *, level: float = VERDICT_LEVEL) -> list[str]:
    """The first screen in a few lines: one verdict per model, its operating point and its power."""
    lines = []
    found = verdicts(rows, models, level=level)
    for verdict in found:
        lines.append(verdict_sentence(rows, verdict, level=level))
        lines.append(operating_sentence(rows, verdict.model_id))
        lines.append(power_sentence(rows, verdict, level=level))
    if found and all(v.word == "not distinguishable" for v in found):
        lines.insert(0, f"No model is distinguishable from the baseline {rows.names[rows.baseline_id]}.")
    return lines


def verdict_section(rows: RunRows, models: Sequence[str], *, level: float = VERDICT_LEVEL) -> Section | None:
    """The report's first section: the verdict table and the sentences behind it."""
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
                interval(v.low, v.high, style="signed"),
                p_value(v.p),
                p_value(v.p_holm),
                num(v.detectable, 3),
                percent(v.power, 0),
            )
        )
        flags.append({"better": "best", "worse": "worse"}.get(v.word, ""))
    table = Table(
        f"Against {rows.names[rows.baseline_id]}",
        (
            "model",
            "verdict",
            "ΔAUC",
            "95% (paired scene bootstrap)",
            "p (DeLong)",
            "p (Holm)",
            f"detectable ΔAUC ({TARGET_POWER:.0%} power)",
            "power for the observed ΔAUC",
        ),
        tuple(table_rows),
        flags=tuple(flags),
        note=f"Verdict: {_level_text(found[0], level)} (family-wise, two-sided). 'Detectable' is the "
        f"smallest AUC difference this test set would show {TARGET_POWER:.0%} of the time at the level "
        "of the first Holm step (Obuchowski & McClish's formula with DeLong's variances, as pROC's "
        "power.roc.test).",
    )
    paragraphs = tuple(verdict_lines(rows, models, level=level))
    return Section("Verdict", paragraphs=paragraphs, tables=(table,))
