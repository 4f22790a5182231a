"""A model as the cell's picker: `ModelPolicy`, the `pickeval.sim.policy.ScenePolicy` of the closed loop.

Per scene the model scores every candidate (`pickeval.loop.scoring`) and the rule decides:

- ``argmax``: the best score is executed (the first of tied maxima, as the cell's picker breaks ties);
- ``threshold``: the best score is executed if it reaches ``threshold``, else no pick: the cell logs the
  scene with its candidates and no attempt and leaves the tote as it was (its one no-pick action, see
  `pickeval.sim.policy`). For the picker the threshold is on its ranking score, not a probability.

A candidate the model cannot score (NaN) is never executed; a scene where none can be scored is a no
pick. The choice is deterministic: the log records ``policy = "model:<name>"`` and propensity 1 (its
source ``logged``), so an off-policy estimator refuses such a log as it refuses ``standard``'s.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Literal, get_args

import numpy as np

from pickeval.errors import ConfigError
from pickeval.loop.scoring import CandidateScorer, ClosedLoopModelError, checkpoint_folder, load_scorer
from pickeval.models.checkpoint import read_checkpoint
from pickeval.sim.picker import Choice

if TYPE_CHECKING:
    from pathlib import Path

    from pickeval.features.config import FeatureConfig
    from pickeval.sim.policy import SceneView

__all__ = ["RULES", "ModelPolicy", "Rule", "load_policy", "parse_policy"]

Rule = Literal["argmax", "threshold"]
RULES: tuple[str, ...] = get_args(Rule)
POLICY_PREFIX = "model:"


class ModelPolicy:
    """A checkpoint (or ``picker``, ``oracle``) choosing the cell's picks by ``rule``.

    Picklable for the workers of `pickeval.sim.simulate`: the model is loaded on first use in the
    process that runs the cell (spawned workers for a checkpoint: `forks_safely`).
    """

    def __init__(
        self,
        model: str | Path,
        *,
        rule: str = "argmax",
        threshold: float | None = None,
        feature_config: FeatureConfig | None = None,
    ) -> None:
        if rule not in RULES:
            msg = f"--rule {rule!r}: choose one of {', '.join(RULES)}"
            raise ConfigError(msg)
        if rule == "threshold" and (threshold is None or not math.isfinite(threshold)):
            msg = "--rule threshold needs --threshold T (a finite number: no pick below it)"
            raise ConfigError(msg)
        if rule == "argmax" and threshold is not None:
            msg = "--threshold is read by --rule threshold only; add --rule threshold or drop --threshold"
            raise ConfigError(msg)
        self.model = model
        self.rule = rule
        self.threshold = threshold
        self.feature_config = feature_config
        self._scorer: CandidateScorer | None = None
        self._name, self._reads_truth = _describe(model)

    @property
    def name(self) -> str:
        return f"{POLICY_PREFIX}{self._name}"

    @property
    def reads_truth(self) -> bool:
        return self._reads_truth

    @property
    def forks_safely(self) -> bool:
        """Whether a forked worker can load and run the model. A checkpoint cannot: XGBoost runs
        OpenMP threads when it loads a booster, and a child forked after that (this process loads
        the model to check it) waits forever on the parent's threads, which the fork did not copy.
        Its cells run in spawned workers, which load the model themselves."""
        return checkpoint_folder(self.model) is None

    @property
    def scorer(self) -> CandidateScorer:
        if self._scorer is None:
            self._scorer = load_scorer(self.model, feature_config=self.feature_config)
        return self._scorer

    def scores(self, view: SceneView) -> np.ndarray:
        """The model's score of every candidate of ``view``, in candidate order."""
        return self.scorer.scores(view)

    def choose(self, view: SceneView, rng: np.random.Generator) -> Choice | None:
        del rng  # argmax and threshold draw nothing
        if not view.candidates:
            return None
        scores = self.scores(view)
        if scores.shape != (len(view.candidates),):
            msg = f"{self.name}: {scores.size} scores for {len(view.candidates)} candidates"
            raise ClosedLoopModelError(msg)
        finite = np.isfinite(scores)
        if not finite.any():
            return None
        best = int(np.argmax(np.where(finite, scores, -np.inf)))
        if self.rule == "threshold" and not scores[best] >= (self.threshold or 0.0):
            return None
        return Choice(view.candidates[best], 1.0)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_scorer"] = None  # each worker loads its own
        return state


def load_policy(
    model: str | Path,
    *,
    rule: str = "argmax",
    threshold: float | None = None,
    feature_config: FeatureConfig | None = None,
) -> ModelPolicy:
    """The policy of ``model`` by ``rule``, its model loaded now: one that cannot pick in the cell is
    refused before any cell runs."""
    policy = ModelPolicy(model, rule=rule, threshold=threshold, feature_config=feature_config)
    policy.scorer  # noqa: B018  (loads it)
    return policy


def _describe(model: str | Path) -> tuple[str, bool]:
    """The model's name (as the log names the policy) and whether it reads the cell's truth."""
    folder = checkpoint_folder(model)
    if folder is None:
        return str(model), model == "oracle"
    return read_checkpoint(folder).name, False


def parse_policy(text: str) -> str | None:
    """The model of ``--policy model:CKPT`` (None for a policy of the cell); `ConfigError` without one."""
    if not text.startswith(POLICY_PREFIX):
        return None
    model = text.removeprefix(POLICY_PREFIX)
    if not model:
        msg = "--policy model: names no model; give model:CKPT_DIR, model:picker or model:oracle"
        raise ConfigError(msg)
    return model
