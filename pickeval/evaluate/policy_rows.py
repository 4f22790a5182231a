"""What a policy evaluation stores and prints: one row per target, rate and estimator.

``status`` says how to read a row: ``ok`` (the interval says something), ``too_few`` (its numbers are
kept for diagnosis, but the interval says nothing: "too few to tell") and ``not_estimated`` (the log
cannot answer it at all, with the reason). Printed and reported values never show a ``too_few`` or
``not_estimated`` number alone. An ``ok`` row may carry a caveat as its reason (the direct
method's: its interval leaves out the reward model's error).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

import pyarrow as pa
import pyarrow.compute as pc

from pickeval.errors import ConfigError
from pickeval.lake.results import read_result
from pickeval.metrics.exploration import exploration_size
from pickeval.schemas.results import ALL_CELLS, POLICY_EVALUATIONS
from pickeval.schemas.tabular import Tabular

if TYPE_CHECKING:
    from datetime import datetime

    from pickeval.lake import Lake

__all__ = ["PolicyEvaluationRun", "PolicyRow", "read_policy_run", "rows_of", "shown_value"]

TABLE = "policy_evaluations"
LOGGING_ID = "logging"
"""The ``model_id`` of the logging policy's own observed rates."""


@dataclass(frozen=True)
class PolicyRow:
    """One estimate (or observed rate) of one policy's rate, as the table stores it."""

    model_id: str
    model_name: str
    model_kind: str
    role: str  # target or logging
    rate: str
    estimator: str
    estimate: float
    low: float
    high: float
    status: str  # ok, too_few, not_estimated
    reason: str
    truth: float | None
    effective_sample_size: float
    matches: int
    n_scenes: int
    n_groups: int
    accepted_share: float | None
    reward_model_id: str | None


def shown_value(
    estimate: float, low: float, high: float, status: str, reason: str, *, why: bool = True
) -> str:
    """A rate as a person reads it: ``0.945 [0.931, 0.958]``, or that (and, with ``why``, why) it
    cannot be told."""
    if status == "not_estimated":
        return f"not estimated ({reason})" if why else "not estimated"
    if status == "too_few" or not all(math.isfinite(v) for v in (estimate, low, high)):
        return f"too few to tell ({reason})" if reason and why else "too few to tell"
    shown = f"{estimate:.4f} [{low:.4f}, {high:.4f}]"
    return f"{shown} ({reason})" if reason and why else shown


@dataclass(frozen=True)
class PolicyEvaluationRun(Tabular):
    """The result of `evaluate_policies`: the rows as stored, and what the run read."""

    run_id: str
    created_at: datetime
    rule: str
    threshold: float | None
    split: str  # the split whose role's scenes were read ('' for every logged scene)
    split_role: str  # that role, or 'all'
    confidence: float
    n_replicates: int
    seed: int
    rows: tuple[PolicyRow, ...]
    logging_policies: tuple[str, ...]
    source_set: str
    n_sources: int
    n_scenes: int
    notes: tuple[str, ...] = ()
    stored: bool = False  # False when the same run was stored before, or storing was not asked
    lake_version: int | None = None  # the lake snapshot the run read (None: not recorded)

    def to_arrow(self) -> pa.Table:
        return self.table()

    def table(self) -> pa.Table:
        """The rows as the ``policy_evaluations`` table holds them."""
        records = [
            {
                **asdict(r),
                "run_id": self.run_id,
                "created_at": self.created_at,
                "rule": self.rule,
                "threshold": self.threshold,
                "split": self.split,
                "split_role": self.split_role,
                "confidence": self.confidence,
                "n_replicates": self.n_replicates,
                "seed": self.seed,
                "logging_policies": ",".join(self.logging_policies),
                "source_set": self.source_set,
                "n_sources": self.n_sources,
                "lake_version": self.lake_version,
                "cell_id": ALL_CELLS,
                "date": self.created_at.date().isoformat(),
            }
            for r in self.rows
        ]
        return pa.Table.from_pylist(records, schema=POLICY_EVALUATIONS)

    def row(self, model_id: str, rate: str, estimator: str) -> PolicyRow:
        for r in self.rows:
            if (r.model_id, r.rate, r.estimator) == (model_id, rate, estimator):
                return r
        msg = f"policy run {self.run_id}: no {estimator} estimate of {rate} for {model_id}"
        raise KeyError(msg)

    def lines(self, *, estimators: tuple[str, ...] = ("snips", "dr")) -> list[str]:
        """The console summary: per target and rate the chosen estimators beside the logged rate and
        the truth; every estimator is in the stored rows (`pickeval sql`: ``policy_estimates``)."""
        rule = self.rule if self.threshold is None else f"{self.rule} {self.threshold:g}"
        scope = f" ({self.split} / {self.split_role})" if self.split else ""
        out = [
            f"policy-eval {self.run_id}: {self.n_scenes} logged scenes{scope} of {self.n_sources} sources "
            f"(logging policy {', '.join(self.logging_policies) or 'unnamed'}), rule {rule}, "
            f"{self.confidence:.0%} tote-bootstrap intervals of {self.n_replicates} replicates, lake version "
            f"{'not recorded' if self.lake_version is None else self.lake_version}"
        ]
        out += [f"note: {n}" for n in self.notes]
        logged = {r.rate: r for r in self.rows if r.role == "logging"}
        targets = list(dict.fromkeys((r.model_id, r.model_name) for r in self.rows if r.role == "target"))
        for model_id, name in targets:
            own = [r for r in self.rows if r.model_id == model_id]
            out += _target_lines(name, own, logged, estimators)
        out.append("stored" if self.stored else "not stored (stored before, or --no-store)")
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "run_id": self.run_id,
            "created_at": self.created_at.isoformat(),
            "rule": self.rule,
            "threshold": self.threshold,
            "split": self.split,
            "split_role": self.split_role,
            "logging_policies": list(self.logging_policies),
            "source_set": self.source_set,
            "n_sources": self.n_sources,
            "n_scenes": self.n_scenes,
            "lake_version": self.lake_version,
            "notes": list(self.notes),
            "rows": [{k: _json_number(v) for k, v in asdict(r).items()} for r in self.rows],
        }


def rows_of(table: pa.Table) -> list[PolicyRow]:
    """The stored rows of ``table`` (``policy_evaluations`` columns) as `PolicyRow` objects."""
    names = list(PolicyRow.__dataclass_fields__)
    columns = {name: table.column(name).to_pylist() for name in names}
    return [PolicyRow(**{name: columns[name][k] for name in names}) for k in range(table.num_rows)]


def _json_number(value: object) -> object:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _target_lines(
    name: str, own: list[PolicyRow], logged: dict[str, PolicyRow], estimators: tuple[str, ...]
) -> list[str]:
    """One target's lines: its support, then per rate the estimators beside the truth and the log."""
    first = own[0]
    accepted = "" if first.accepted_share is None else f", picks in {first.accepted_share:.1%} of scenes"
    ess = max((r.effective_sample_size for r in own), default=0.0)
    per_scene = f" ({ess / first.n_scenes:.4f} per scene)" if first.n_scenes else ""
    matches = max((r.matches for r in own), default=0)
    out = [
        f"{name} as the picker: {first.n_scenes} scenes, ESS {ess:.1f}{per_scene}, "
        f"{matches} matches{accepted}"
    ]
    # An estimator the log cannot give for any rate of this target is said once, not on every rate.
    never = {}
    for estimator in estimators:
        reasons = {r.reason for r in own if r.estimator == estimator}
        if all(r.status == "not_estimated" for r in own if r.estimator == estimator) and len(reasons) == 1:
            never[estimator] = reasons.pop()
    for estimator, reason in never.items():
        out.append(f"  {estimator}: not estimated ({reason})")
    for rate in dict.fromkeys(r.rate for r in own):
        parts = [
            f"{r.estimator} {shown_value(r.estimate, r.low, r.high, r.status, r.reason, why=False)}"
            for r in own
            if r.rate == rate and r.estimator in estimators and r.estimator not in never
        ]
        truth = next((r.truth for r in own if r.rate == rate and r.truth is not None), None)
        if truth is not None:
            parts.append(f"truth {truth:.4f}")
        if rate in logged:
            g = logged[rate]
            parts.append(f"logged {shown_value(g.estimate, g.low, g.high, g.status, g.reason, why=False)}")
        out.append(f"  {rate}: " + "; ".join(parts))
    needed = _exploration_needed(ess / first.n_scenes if first.n_scenes else 0.0, logged)
    if needed:
        out.append(f"  logged scenes like these to see a {HALVING:.0%} fall with 80% power (SNIPS): {needed}")
    return out


HALVING = 0.5
"""The change `lines` sizes the exploration for: a fall of each failure code's logged rate by half."""


def _exploration_needed(ess_per_scene: float, logged: dict[str, PolicyRow]) -> str:
    """For each failure code the log saw, the logged scenes of the same make-up (ESS per scene) that a
    fall of its rate by half needs (`pickeval.metrics.exploration_size`, two-sided alpha 0.05; the
    logged rate taken as known: it is measured on every scene, the target's on its matches)."""
    if not 0.0 < ess_per_scene <= 1.0:
        return ""
    parts = []
    for rate, row in logged.items():
        if rate == "success" or not 0.0 < row.estimate < 1.0:
            continue
        size = exploration_size(row.estimate, -HALVING * row.estimate, ess_per_scene=ess_per_scene)
        parts.append(f"{rate} {math.ceil(size.scenes):,}" if math.isfinite(size.scenes) else f"{rate} never")
    return ", ".join(parts)


def read_policy_run(lake: Lake, run_id: str | None = None) -> pa.Table:
    """The stored rows of policy run ``run_id`` (default: the newest run)."""
    rows = (
        read_result(lake, TABLE)
        if run_id is None
        else read_result(lake, TABLE, filter=pc.field("run_id") == run_id)
    )
    if rows.num_rows == 0:
        what = "no policy evaluation yet" if run_id is None else f"no policy evaluation run {run_id!r}"
        msg = f"{lake.path}: {what}; run `pickeval policy-eval --lake LAKE --models MODEL`"
        raise ConfigError(msg)
    if run_id is None:
        newest = pc.max(rows["created_at"]).as_py()
        latest = rows.filter(pc.equal(rows["created_at"], newest))
        run = sorted(set(latest["run_id"].to_pylist()))[-1]
        rows = rows.filter(pc.equal(rows["run_id"], run))
    return rows
