"""The terminal summary of an evaluation run, as plain lines (the CLI prints them)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from pickeval.evaluate.overlap import OVERLAP_WARNING

if TYPE_CHECKING:
    from pickeval.evaluate.result import EvaluationRun

__all__ = ["MIN_FAILURES_FOR_INTERVAL", "summary_lines"]

MIN_FAILURES_FOR_INTERVAL = 10
"""Below this many failures of a code (model and baseline together) a relative change and its
bootstrap interval say more about chance than about the models: the line says so instead."""


def _f(value: float | None, spec: str = ".3f") -> str:
    return "n/a" if value is None or not math.isfinite(value) else format(value, spec)


def _p(value: float | None) -> str:
    return "n/a" if value is None else f"{value:.2g}"


def _count(rate: float, accepted: float) -> int:
    return round(rate * accepted) if math.isfinite(rate) else 0


def _version(version: int | None) -> str:
    return "not recorded" if version is None else str(version)


def summary_lines(run: EvaluationRun) -> list[str]:
    """AUC with intervals per model, DeLong's p against the baseline, and the failure breakdown at the
    baseline's operating acceptance; an allowed train/test overlap first."""
    where = f"split {run.split} / {run.role}" if run.split else "all picks (no split)"
    # An allowed train/test overlap comes first: every number below is optimistic for that model.
    flagged = [w for w in run.warnings if w.startswith(OVERLAP_WARNING)]
    lines = [
        *(f"warning: {w}" for w in flagged),
        f"evaluation {run.run_id} on {where}: {run.n} picks ({run.n_success} successes, {run.n_failure} "
        f"failures), baseline {run.baseline.name}, lake version {_version(run.lake_version)}"
        + ("" if run.stored else " (already stored)"),
        "",
        f"{'model':<16} {'AUC':>6} {'DeLong 95%':>15} {'bootstrap 95%':>15} {'dAUC':>7} {'p (DeLong)':>10}",
    ]
    for model in run.models:
        mid = model.model_id
        d = run.metric(mid, "auc", method="delong")
        b = run.metric(mid, "auc", method="scene_bootstrap")
        diff, p = "", ""
        if mid != run.baseline.model_id:
            diff = _f(run.metric(mid, "auc_difference", method="delong_paired").value, "+.3f")
            p = _p(run.metric(mid, "delong_p").value)
        lines.append(
            f"{model.name:<16} {_f(d.value):>6} {_f(d.low) + '-' + _f(d.high):>15} "
            f"{_f(b.low) + '-' + _f(b.high):>15} {diff:>7} {p:>10}"
        )
    for mid, breakdown in run.breakdowns.items():
        name = next(m.name for m in run.models if m.model_id == mid)
        k = int(np.argmin(np.abs(breakdown.acceptance - run.acceptance)))
        lines += [
            "",
            f"failures among accepted picks at {run.acceptance:.0%} acceptance, "
            f"{name} vs {run.baseline.name}:",
            f"  {'code':<14} {name[:14]:>16} {run.baseline.name[:14]:>16} {'change':>8} {'95% interval':>18}",
        ]
        accepted_model = breakdown.model_acceptance[k] * run.n
        accepted_base = breakdown.baseline_acceptance[k] * run.n
        for c, code in enumerate(breakdown.codes):
            change = breakdown.relative_change
            model_rate, base_rate = (
                breakdown.model_rate.estimate[k, c],
                breakdown.baseline_rate.estimate[k, c],
            )
            model_n = _count(model_rate, accepted_model)
            base_n = _count(base_rate, accepted_base)
            if model_n + base_n < MIN_FAILURES_FOR_INTERVAL:
                verdict, interval = "", f"too few ({model_n + base_n})"
            else:
                verdict = _f(change.estimate[k, c], "+.0%")
                interval = _f(change.low[k, c], "+.0%") + " .. " + _f(change.high[k, c], "+.0%")
            model_text = f"{model_n} ({_f(model_rate, '.2%')})"
            base_text = f"{base_n} ({_f(base_rate, '.2%')})"
            lines.append(f"  {code:<14} {model_text:>16} {base_text:>16} {verdict:>8} {interval:>18}")
    lines += [f"warning: {w}" for w in run.warnings if w not in flagged]
    return lines
