"""Each model as the picker: off-policy estimates of its success and failure-code rates from the log.

For every target (the engineered picker first, then each model named) the rule turns its stored
candidate scores into a choice per scene: ``argmax`` picks its top-scored candidate; ``threshold``
picks it only where that score reaches the threshold, and picks nothing elsewhere. Every estimator of
`pickeval.metrics.off_policy` then estimates each rate with a tote-bootstrap interval, its effective
sample size and its matches, beside the logging policy's own observed rate and, where the cell logs
``candidate_truth``, the one-step truth (the mean over the same scenes of the chosen candidate's
probability of that outcome).

What the threshold rule can be asked: a scene where the target picks nothing has no logged
counterpart (the lake logs executed picks only, so no scene of the log shows what leaving an item
leads to), and nothing is estimated for it. The rates are those of the picks the target makes: the
estimators run on the scenes it picks in (a share known exactly from the scores, ``accepted_share``),
which is a subpopulation fixed by the scenes' candidates, so every estimator stays valid there. The
per-scene rates (counting a skipped scene as no success) would need the value of not picking: not
estimated, and said so.

The direct method and the doubly robust estimators need a reward model: ``reward_model`` (a model
whose candidate scores are success probabilities), or by default each target's own scores where
they are probabilities (the picker's score is not one: its DM and DR rows say so). A model predicts
success only: for a failure code, the reward model's failure probability is split by the code's
share among the log's failures (docs/off-policy.md), a crude model the doubly robust estimators
correct and the direct method does not.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
import pyarrow.compute as pc

from pickeval.config import Range, check_fields
from pickeval.errors import ConfigError
from pickeval.evaluate.overlap import check_overlap, overlap_warnings
from pickeval.evaluate.pinned import latest, pinned
from pickeval.evaluate.policy_inputs import (
    RATES,
    LoggedPicks,
    PolicyEvaluationError,
    candidate_scores,
    candidate_truth,
    read_logged_picks,
)
from pickeval.evaluate.policy_rows import LOGGING_ID, TABLE, PolicyEvaluationRun, PolicyRow
from pickeval.evaluate.rows import bootstrap_seed
from pickeval.evaluate.run import _members, _resolve_split
from pickeval.lake import Lake
from pickeval.lake.results import read_result, write_partitioned
from pickeval.metrics.bootstrap import scene_bootstrap
from pickeval.metrics.errors import MetricError
from pickeval.metrics.off_policy import ESTIMATORS, argmax_target, off_policy_estimates
from pickeval.models.predict import load_model
from pickeval.models.training_picks import training_picks_of

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from pickeval.models.contract import Model, ModelInfo
    from pickeval.models.predict import ModelRef

__all__ = ["PolicyEvalOptions", "evaluate_policies"]

POLICY_ROWS_VERSION = 1
"""Which rows a policy run stores; part of the run id."""
_NEEDS_REWARD_MODEL = ("dm", "dr", "switch_dr", "dr_shrinkage")
DM_CAVEAT = (
    "model-based: the interval resamples scenes with the reward model held fixed, so the model's own "
    "error is not in it; read DR or SNIPS for a verdict"
)
"""The reason an ``ok`` direct-method row carries: its interval can be narrow and wrong (a reward
model that scores every target alike gives a tight interval around its own mean)."""


@dataclass(frozen=True)
class PolicyEvalOptions:
    rule: Literal["argmax", "threshold"] = "argmax"
    threshold: float | None = None  # the threshold rule's score below which the target picks nothing
    estimators: tuple[str, ...] = ESTIMATORS
    n_replicates: Annotated[int, Range(2, 100_000)] = 1000
    seed: int = 0
    confidence: Annotated[float, Range(0, 1, min_open=True, max_open=True)] = 0.95
    min_matches: Annotated[int, Range(0, 1_000_000_000)] = 10  # fewer matching scenes: too few to tell
    # Fewer scenes' worth of evidence in the importance weights: too few to tell (metrics.off_policy).
    min_effective_sample_size: Annotated[float, Range(0, None)] = 30.0
    max_interval_width: Annotated[float, Range(0, None, min_open=True)] = 0.2  # wider: too few to tell
    # Fewer matching scenes with the outcome (or without it): a bootstrap of a handful of picks.
    min_events: Annotated[int, Range(0, 1_000_000_000)] = 5

    def __post_init__(self) -> None:
        check_fields(self)
        if (self.rule == "threshold") != (self.threshold is not None):
            msg = "--threshold goes with --rule threshold (and that rule needs one): give both or neither"
            raise ConfigError(msg)
        unknown = [e for e in self.estimators if e not in ESTIMATORS]
        if unknown or not self.estimators:
            msg = f"--estimators {','.join(self.estimators)}: choose from {', '.join(ESTIMATORS)}"
            raise ConfigError(msg)


@dataclass(frozen=True)
class _Target:
    info: ModelInfo
    label: str  # as the user named it (a checkpoint folder, or the model's name)
    scores: NDArray[np.float64]  # per logged candidate, NaN where unscored
    reward: NDArray[np.float64] | None  # success probabilities of the reward model, per candidate
    reward_id: str | None
    no_reward_reason: str


def _targets(
    lake: Lake, log: LoggedPicks, named: Sequence[tuple[str, Model]], reward_model: Model | None
) -> list[_Target]:
    seen: set[str] = set()
    infos = []
    for label, model in named:
        if model.info.model_id not in seen:
            seen.add(model.info.model_id)
            infos.append((label, model.info))
    shared = None if reward_model is None else reward_model.info
    if shared is not None and shared.score_kind != "probability":
        msg = f"--reward-model {shared.name}: its scores are no probabilities; name a probability model"
        raise ConfigError(msg)
    shared_scores = None if shared is None else candidate_scores(lake, log, shared.model_id)
    out = []
    for label, info in infos:
        scores = candidate_scores(lake, log, info.model_id)
        if np.isnan(scores).all():
            msg = (
                f"{lake.path}: model {label} scored no logged candidate; run "
                f"`pickeval predict --lake {lake.path} --model {label} --candidates` first"
            )
            raise PolicyEvaluationError(msg)
        if shared is not None:
            out.append(_Target(info, label, scores, shared_scores, shared.model_id, ""))
        elif info.score_kind == "probability":
            out.append(_Target(info, label, scores, scores, info.model_id, ""))
        else:
            reason = f"{info.name}'s score is no probability; pass --reward-model"
            out.append(_Target(info, label, scores, None, None, reason))
    return out


def _scene_mask(values: NDArray[np.float64], offsets: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Scenes whose every candidate has a finite value."""
    bad = np.add.reduceat((~np.isfinite(values)).astype(np.int64), offsets[:-1])
    return np.asarray(bad == 0)


def _subset(
    offsets: NDArray[np.int64], keep: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Offsets of the kept scenes and the mask of their candidates."""
    sizes = np.diff(offsets)
    return np.concatenate(([0], np.cumsum(sizes[keep]))).astype(np.int64), np.repeat(keep, sizes)


def _reward_model(rate: str, q: NDArray[np.float64], log_codes: NDArray[np.object_]) -> NDArray[np.float64]:
    """Per candidate the predicted probability of ``rate``: success as predicted; a failure code as the
    failure probability times the code's share among the log's failures."""
    if rate == "success":
        return q
    failures = log_codes != "success"
    share = float(np.count_nonzero(log_codes[failures] == rate)) / max(int(failures.sum()), 1)
    return (1.0 - q) * share


class _Evaluator:
    def __init__(
        self, log: LoggedPicks, truth: dict[str, NDArray[np.float64]] | None, options: PolicyEvalOptions
    ) -> None:
        self.log, self.truth, self.options = log, truth, options
        self.logged_rate = {rate: float(log.reward(rate).mean()) for rate in RATES}

    def judged(
        self,
        rate: str,
        status: str,
        reason: str,
        interval: tuple[float, float],
        events: tuple[int, int],
        *,
        scenes: str = "matching scenes",
    ) -> tuple[str, str]:
        """``too_few`` also where the matching scenes hold fewer than ``min_events`` with the outcome
        (or without it): the bootstrap of a handful of picks, [0, 0] for a code never seen; and where
        the interval is wider than the rate the log observes (or, above 0.5, than its complement): it
        cannot tell a halving of the rate from a doubling (an absolute width means nothing for a rare
        code, nor for the few failures a high success rate leaves)."""
        if status != "ok":
            return status, reason
        low, high = interval
        with_outcome, matched = events
        fewest = min(with_outcome, matched - with_outcome)
        if fewest < self.options.min_events:
            side = "with" if with_outcome <= matched - with_outcome else "without"
            minimum = self.options.min_events
            return (
                "too_few",
                f"{fewest} of {matched} {scenes} {side} {rate}, fewer than min_events={minimum}",
            )
        logged = self.logged_rate[rate]
        if high - low > min(logged, 1.0 - logged):
            # A rate near 1 (success) is read by its complement, the failures it leaves.
            what = f"the logged {rate} rate {logged:.3g}"
            if logged > 0.5:
                what = f"1 - the logged {rate} rate ({1.0 - logged:.3g})"
            reason = (
                f"interval width {high - low:.3g} exceeds {what}: it cannot tell a halving from a doubling"
            )
            return "too_few", reason
        return status, reason

    def target_rows(self, target: _Target) -> tuple[list[PolicyRow], list[str]]:
        log, options = self.log, self.options
        usable = _scene_mask(target.scores, log.offsets)
        if target.reward is not None:
            usable &= _scene_mask(target.reward, log.offsets)
        notes = []
        if not usable.all():
            notes.append(
                f"{target.info.name}: {int((~usable).sum())} scenes without every candidate scored left out"
            )
        offsets, cands = _subset(log.offsets, usable)
        scores = target.scores[cands]
        accepted_share = None
        if options.rule == "threshold" and options.threshold is not None:
            top = np.maximum.reduceat(scores, offsets[:-1]) if scores.size else np.array([])
            picks_here = top >= options.threshold
            accepted_share = float(picks_here.mean()) if picks_here.size else 0.0
            keep = usable.copy()
            keep[np.flatnonzero(usable)] = picks_here
            usable = keep
            offsets, cands = _subset(log.offsets, usable)
            scores = target.scores[cands]
        rows: list[PolicyRow] = []
        for rate in RATES:
            rows += self._rate_rows(target, rate, usable, offsets, cands, scores, accepted_share)
        return rows, notes

    def _rate_rows(
        self,
        target: _Target,
        rate: str,
        usable: NDArray[np.bool_],
        offsets: NDArray[np.int64],
        cands: NDArray[np.bool_],
        scores: NDArray[np.float64],
        accepted_share: float | None,
    ) -> list[PolicyRow]:
        log, options, info = self.log, self.options, target.info
        n_scenes = int(usable.sum())
        wanted = list(options.estimators)
        with_model = [e for e in wanted if e not in _NEEDS_REWARD_MODEL or target.reward is not None]
        truth = None
        if self.truth is not None and rate in self.truth and n_scenes:
            p = self.truth[rate][cands]
            if np.isfinite(p).all():
                truth = float(np.add.reduceat(argmax_target(scores, offsets) * p, offsets[:-1]).mean())
        # Every row of this target and rate; an estimator that cannot run keeps it as it is.
        template = PolicyRow(
            model_id=info.model_id,
            model_name=info.name,
            model_kind=info.kind,
            role="target",
            rate=rate,
            estimator="",
            estimate=math.nan,
            low=math.nan,
            high=math.nan,
            status="not_estimated",
            reason="",
            truth=truth,
            effective_sample_size=0.0,
            matches=0,
            n_scenes=n_scenes,
            n_groups=0,
            accepted_share=accepted_share,
            reward_model_id=target.reward_id,
        )

        def missing(estimator: str, reason: str) -> PolicyRow:
            return replace(template, estimator=estimator, reason=reason)

        if n_scenes == 0:
            reason = (
                "no logged scene where the target picks" if accepted_share is not None else "no scored scene"
            )
            return [missing(e, reason) for e in wanted]
        q = None
        if target.reward is not None:
            q = _reward_model(rate, target.reward[cands], log.outcome_code[usable])
        try:
            result = off_policy_estimates(
                offsets,
                log.logged[usable],
                log.propensity[usable],
                log.reward(rate)[usable],
                argmax_target(scores, offsets),
                groups=log.groups[usable],
                reward_model=q,
                estimators=with_model,
                n_replicates=options.n_replicates,
                seed=bootstrap_seed(options.seed, info.model_id, rate),
                confidence=options.confidence,
                min_matches=options.min_matches,
                max_interval_width=options.max_interval_width,
                min_effective_sample_size=options.min_effective_sample_size,
            )
        except MetricError as err:  # e.g. the scenes it picks in were all logged deterministically
            return [missing(e, str(err)) for e in wanted]
        matched = argmax_target(scores, offsets)[offsets[:-1] + log.logged[usable]] > 0.0
        events = (int(np.count_nonzero(log.reward(rate)[usable][matched])), int(matched.sum()))
        rows = []
        for estimator in wanted:
            if estimator not in with_model:
                rows.append(missing(estimator, target.no_reward_reason))
                continue
            e = result[estimator]
            status, reason = self.judged(rate, e.status, e.reason, (e.low, e.high), events)
            if estimator == "dm" and status == "ok":
                reason = DM_CAVEAT
            rows.append(
                replace(
                    template,
                    estimator=estimator,
                    estimate=e.estimate,
                    low=e.low,
                    high=e.high,
                    status=status,
                    reason=reason,
                    effective_sample_size=e.effective_sample_size,
                    matches=e.matches,
                    n_groups=result.n_groups,
                )
            )
        return rows

    def logging_rows(self) -> list[PolicyRow]:
        """The logging policy's own observed rates over every logged scene, with tote-bootstrap intervals."""
        log, options = self.log, self.options
        rows = []
        for rate in RATES:
            reward = log.reward(rate)
            interval = scene_bootstrap(
                _mean,
                reward,
                reward,
                groups=log.groups,
                n_replicates=options.n_replicates,
                seed=bootstrap_seed(options.seed, LOGGING_ID, rate),
                confidence=options.confidence,
            )
            width = interval.high - interval.low
            reason = (
                f"interval width {width:.3g} exceeds max_interval_width={options.max_interval_width}"
                if width > options.max_interval_width
                else ""
            )
            events = (int(np.count_nonzero(reward)), log.n_scenes)
            status, reason = self.judged(
                rate,
                "too_few" if reason else "ok",
                reason,
                (interval.low, interval.high),
                events,
                scenes="logged scenes",
            )
            rows.append(
                PolicyRow(
                    model_id=LOGGING_ID,
                    model_name=LOGGING_ID,
                    model_kind="logging",
                    role="logging",
                    rate=rate,
                    estimator="observed",
                    estimate=interval.estimate,
                    low=interval.low,
                    high=interval.high,
                    status=status,
                    reason=reason,
                    truth=None,
                    effective_sample_size=float(log.n_scenes),
                    matches=log.n_scenes,
                    n_scenes=log.n_scenes,
                    n_groups=interval.n_groups,
                    accepted_share=None,
                    reward_model_id=None,
                )
            )
        return rows


def _mean(values: NDArray[np.generic], _unused: NDArray[np.generic]) -> float:
    return float(np.asarray(values, dtype=np.float64).mean())


def _run_id(
    targets: Sequence[_Target], log: LoggedPicks, options: PolicyEvalOptions, *, scope: tuple[str, str]
) -> str:
    payload = {
        "scope": list(scope),
        "version": POLICY_ROWS_VERSION,
        "targets": [t.info.model_id for t in targets],
        "reward": [t.reward_id for t in targets],
        "options": asdict(options),
        "source_set": log.source_set,
        "n_scenes": log.n_scenes,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:16]


def evaluate_policies(
    lake: Lake | Path | str,
    models: Sequence[ModelRef | Model],
    *,
    options: PolicyEvalOptions | None = None,
    reward_model: ModelRef | Model | None = None,
    split: str | None = None,
    role: str = "test",
    allow_overlap: bool = False,
    store: bool = True,
) -> PolicyEvaluationRun:
    """Estimate each of ``models`` (and the engineered picker) as the cell's picker from the lake's
    exploration log, store the rows in ``policy_evaluations`` (unless ``store`` is False) and return
    them. The scenes are those of the ``role`` picks of ``split`` (default: the split the models
    were trained on; every logged scene when none was); `TrainTestOverlapError` when a model (or the
    reward model) learned from one of them, unless ``allow_overlap``. `PolicyEvaluationError` for a
    log without propensities or logged deterministically, and for a model that scored no logged
    candidate (``pickeval predict --candidates`` writes them)."""
    given = lake if isinstance(lake, Lake) else Lake(lake)
    lake = pinned(given)  # one snapshot for every read, recorded in the rows
    options = options or PolicyEvalOptions()
    named = [("picker", load_model("picker"))]
    named += [
        (str(m) if isinstance(m, str | Path) else load_model(m).info.name, load_model(m)) for m in models
    ]
    reward = None if reward_model is None else load_model(reward_model)
    learners = [m for _, m in named] + ([reward] if reward is not None else [])
    split = _resolve_split(split, [m.info for m in learners])
    members = _members(lake, split, role if split is not None else "all")
    # As in every evaluation: a model that learned from a logged pick is not estimated on it.
    overlaps = check_overlap(
        [(m.info, training_picks_of(m)) for m in learners],
        members,
        role=role if split is not None else "all",
        allow_overlap=allow_overlap,
    )
    log = read_logged_picks(lake, pick_ids=members)
    if (log.propensity == 1.0).all():
        msg = (
            f"{lake.path}: no support: the logging policy chose deterministically (every propensity is 1, "
            f"policy {', '.join(log.policies) or 'unnamed'}); log an exploration policy (uniform, "
            "epsilon-greedy, softmax) to estimate another policy"
        )
        raise PolicyEvaluationError(msg)
    targets = _targets(lake, log, named, reward)
    evaluator = _Evaluator(log, candidate_truth(lake, log), options)
    rows, notes = evaluator.logging_rows(), [*overlap_warnings(overlaps), *log.notes]
    for target in targets:
        target_rows, target_notes = evaluator.target_rows(target)
        rows += target_rows
        notes += target_notes
    if options.rule == "threshold":
        notes.append(
            "threshold rule: rates are per pick the target makes, on the scenes it picks in; what a skipped "
            "scene leads to has no logged support and is not estimated"
        )
    run_id = _run_id(targets, log, options, scope=(split or "", role if split is not None else "all"))
    run = PolicyEvaluationRun(
        run_id=run_id,
        created_at=datetime.now(UTC).replace(microsecond=0),
        rule=options.rule,
        threshold=options.threshold,
        split=split or "",
        split_role=role if split is not None else "all",
        confidence=options.confidence,
        n_replicates=options.n_replicates,
        seed=options.seed,
        rows=tuple(rows),
        logging_policies=log.policies,
        source_set=log.source_set,
        n_sources=log.n_sources,
        n_scenes=log.n_scenes,
        notes=tuple(notes),
        lake_version=lake.version,
    )
    if not store:
        return run
    write = latest(given)
    with write.lock("pickeval policy-eval"):
        if read_result(write, TABLE, filter=pc.field("run_id") == run_id).num_rows:
            return run
        write_partitioned(write, TABLE, run.table(), prefix=f"peval-{run_id}", key="model_id")
    return PolicyEvaluationRun(**{**run.__dict__, "stored": True})
