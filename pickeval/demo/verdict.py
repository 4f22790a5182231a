"""The demo's verdict: a model against the baseline on the test picks, in words, with its numbers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from pickeval.evaluate import EvaluationRun

__all__ = ["Outcome", "Verdict", "verdicts_of"]

Outcome = Literal["better", "worse", "not distinguishable"]


@dataclass(frozen=True)
class Verdict:
    """``model`` against ``baseline``: DeLong's paired two-sided test at ``level``, the AUC difference
    with DeLong's interval. ``planned``: the comparison the demo's size was planned for, and
    ``planned_power`` the power the plan gave it (None: the run is too small to be sized for it);
    the other models are shown beside it at the same level, uncorrected, and say so."""

    model: str
    baseline: str
    auc: float
    baseline_auc: float
    difference: float
    low: float
    high: float
    p_value: float
    level: float
    test_picks: int
    test_failures: int
    planned: bool
    planned_power: float | None = None

    @property
    def outcome(self) -> Outcome:
        if self.p_value >= self.level:
            return "not distinguishable"
        return "better" if self.difference > 0 else "worse"

    def line(self) -> str:
        said = {
            "better": f"{self.model} is better than the {self.baseline}",
            "worse": f"{self.model} is worse than the {self.baseline}",
            "not distinguishable": f"{self.model} is not distinguishable from the {self.baseline}",
        }[self.outcome]
        compared = "<" if self.p_value < self.level else ">="
        if not self.planned:
            kind = "a secondary comparison, not sized"
        elif self.planned_power is None:
            kind = "the planned comparison, on a run too small to be sized for it"
        else:
            kind = f"the planned comparison, sized for power {self.planned_power:.0%}"
        return (
            f"verdict: {said}: AUC {self.auc:.3f} vs {self.baseline_auc:.3f}, difference "
            f"{self.difference:+.3f} (95% DeLong interval {self.low:+.3f} to {self.high:+.3f}), "
            f"DeLong p {_p(self.p_value)} "
            f"{compared} {self.level:g}, on {self.test_picks:,} test picks ({self.test_failures:,} failures; "
            f"{kind})"
        )


def _p(value: float) -> str:
    return f"{value:.2g}" if value >= 1e-4 else f"{value:.1e}"


def verdicts_of(
    run: EvaluationRun, models: list[str], *, planned: str, level: float, planned_power: float | None
) -> tuple[Verdict, ...]:
    """A verdict for each model named in ``models`` (model names as the run holds them) against the
    run's baseline; ``planned`` names the planned comparison's model, sized for ``planned_power``."""
    base = run.baseline
    base_auc = run.metric(base.model_id, "auc", method="delong").value
    out = []
    for info in run.models:
        if info.name not in models or info.model_id == base.model_id:
            continue
        auc = run.metric(info.model_id, "auc", method="delong").value
        diff = run.metric(info.model_id, "auc_difference", method="delong_paired")
        p = run.metric(info.model_id, "delong_p").value
        numbers = [auc, base_auc, diff.value, diff.low, diff.high, p]
        if None in numbers:
            continue  # a model whose scores tie everywhere has no AUC to judge
        a, b, d, low, high, p_value = (float(v) for v in numbers if v is not None)
        out.append(
            Verdict(
                model=info.name,
                baseline=base.name,
                auc=a,
                baseline_auc=b,
                difference=d,
                low=low,
                high=high,
                p_value=p_value,
                level=level,
                test_picks=run.n,
                test_failures=run.n_failure,
                planned=info.name == planned,
                planned_power=planned_power if info.name == planned else None,
            )
        )
    return tuple(out)
