"""How big the demo runs, decided before it runs: the full job is sized by a power computation.

The full demo exists to show the toolkit deciding a comparison: the shallow model against the
engineered picker, DeLong's paired test at level 0.01, on a split by totes. Its size follows from
what the information audit measured on this cell (docs/testbed.md), never from trying
runs until one decides:

- on 2,520 test picks split by tote, with success : failure 9.6 : 1, the picker scored AUC 0.690
  (95 % 0.653-0.727) and XGBoost on the expert features 0.812 (0.781-0.843); an interval's half
  width over z(0.975) is that AUC's standard error;
- the difference to expect at the demo's training size comes from the audit's learning curve
  (XGBoost on 1,170 / 2,340 / 4,555 training picks: 0.792 / 0.802 / 0.812): its largest point at or
  below the demo's training picks, minus the picker's 0.690;
- DeLong's variance of an AUC difference scales as 1 / failures (the rare class bounds it), so the
  audit's variances per failure give the power for any number of test failures, by Obuchowski &
  McClish's formula as pROC's ``power.roc.test`` uses it (`pickeval.metrics.power.paired_power`).
  The covariance of the two AUCs is taken as 0: both rank the same picks and agree on many, so the
  true covariance is positive, the variance of their difference smaller and the true power higher.
  The planned power is a lower bound.

`FULL` is the smallest fleet (scenes per cell in steps of 100) whose expected test failures give a
power of at least 95 % for the expected difference. The test share is large (60 % of the totes):
the demo's claim is the comparison, and the learning curve says 1,170 training picks already give
most of the features' AUC. The quick run is the same path on a few hundred scenes; it is not sized
to decide anything and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from statistics import NormalDist

from pickeval.errors import ConfigError
from pickeval.metrics.power import PairVariance, paired_power
from pickeval.models import ShallowConfig
from pickeval.splits import SplitRule

__all__ = ["AUDIT", "FULL", "QUICK", "AuditReference", "DemoPlan", "PlannedPower", "smallest_plan"]

LEVEL = 0.01  # the planned comparison's two-sided level
TARGET_POWER = 0.95
SCENE_STEP = 100  # the full demo's size is a multiple of this many scenes per cell


@dataclass(frozen=True)
class AuditReference:
    """What the information audit measured on the bundled item cell (docs/testbed.md,
    ``bench/information_audit.py``: two cells of 4,100 scenes, a tote split 50 / 15 / 35)."""

    test_picks: int = 2520
    success_per_failure: float = 9.6
    baseline_auc: float = 0.690
    baseline_interval: tuple[float, float] = (0.653, 0.727)
    model_interval: tuple[float, float] = (0.781, 0.843)
    # (training picks, XGBoost's test AUC) of the learning curve on nested shares of the training totes
    learning_curve: tuple[tuple[int, float], ...] = ((1170, 0.792), (2340, 0.802), (4555, 0.812))

    @property
    def failure_share(self) -> float:
        return 1.0 / (1.0 + self.success_per_failure)

    @property
    def test_failures(self) -> float:
        return self.test_picks * self.failure_share

    def expected_difference(self, training_picks: float) -> float | None:
        """The AUC difference to expect with ``training_picks`` (None below the learning curve)."""
        reached = [auc for picks, auc in self.learning_curve if picks <= training_picks]
        return max(reached) - self.baseline_auc if reached else None

    def variance(self) -> PairVariance:
        """The variances of the two AUCs on the audit's test failures, covariance 0 (a lower bound on
        the power: see the module docstring)."""
        z = NormalDist().inv_cdf(0.975)

        def se(interval: tuple[float, float]) -> float:
            return (interval[1] - interval[0]) / (2.0 * z)

        return PairVariance(
            reference=se(self.baseline_interval) ** 2,
            other=se(self.model_interval) ** 2,
            covariance=0.0,
            n_cases=self.test_failures,
        )


AUDIT = AuditReference()


@dataclass(frozen=True)
class PlannedPower:
    """What a plan expects of its test set, before it runs."""

    training_picks: float
    test_picks: float
    test_failures: float
    difference: float | None  # the expected AUC difference (None: the plan is below the audit's curve)
    power: float | None  # of DeLong's test at `level` for that difference
    level: float = LEVEL

    def line(self) -> str:
        expected = (
            f"about {self.test_picks:,.0f} test picks with {self.test_failures:,.0f} failures "
            f"(success : failure {AUDIT.success_per_failure} : 1 in the audit)"
        )
        if self.difference is None or self.power is None:
            return (
                f"planned: {expected}; {self.training_picks:,.0f} training picks lie below the audit's "
                f"learning curve ({AUDIT.learning_curve[0][0]:,}): not sized to decide a comparison"
            )
        return (
            f"planned: {expected}; at {self.training_picks:,.0f} training picks the audit expects "
            f"shallow {self.difference + AUDIT.baseline_auc:.3f} vs picker {AUDIT.baseline_auc:.3f}: "
            f"DeLong at p < {self.level:g} decides that difference with power {self.power:.0%} or more"
        )


@dataclass(frozen=True)
class DemoPlan:
    """How big the demo runs and how it splits and trains: the full job, or the same path quickly."""

    scenes: int  # per cell
    cells: int
    min_scenes: int  # fewer leave the split too few totes (blocks) for three roles
    rule: SplitRule
    split_name: str
    replicates: int  # bootstrap replicates of the evaluation
    quick: bool
    deep_config: str  # a shipped deep config (`pickeval.models.deep.CONFIG_NAMES`)
    deep_overrides: tuple[tuple[str, float | int | str], ...] = ()
    shallow: ShallowConfig | None = None  # None: the shallow model's defaults
    crop_size: int = 96  # px: the crops the demo computes, and those its deep model reads

    @property
    def picks(self) -> int:
        """Picks the fleet logs: the cell executes one pick per scene."""
        return self.scenes * self.cells

    def power(self, audit: AuditReference = AUDIT) -> PlannedPower:
        training = self.picks * self.rule.train
        test = self.picks * self.rule.test
        failures = test * audit.failure_share
        difference = audit.expected_difference(training)
        power = (
            None
            if difference is None
            else paired_power(difference, audit.variance(), n_cases=failures, sig_level=LEVEL)
        )
        return PlannedPower(training, test, failures, difference, power)

    def with_scenes(self, scenes: int) -> DemoPlan:
        return replace(self, scenes=scenes)


def smallest_plan(plan: DemoPlan, *, power: float = TARGET_POWER, audit: AuditReference = AUDIT) -> DemoPlan:
    """``plan`` with the fewest scenes per cell (a multiple of `SCENE_STEP`) whose planned power is at
    least ``power``."""
    # The power grows with the scenes (more failures, and more training picks on the curve): the
    # first size that reaches it is the smallest.
    for k in range(max(1, math.ceil(plan.min_scenes / SCENE_STEP)), 1000):
        sized = plan.with_scenes(k * SCENE_STEP)
        planned = sized.power(audit)
        if planned.power is not None and planned.power >= power:
            return sized
    msg = f"no fleet of up to {1000 * SCENE_STEP} scenes per cell reaches power {power}"
    raise ConfigError(msg)


# The deep model on a shortened schedule, to keep the whole job within 10 minutes on two cores:
# cpu-small's 100 pretraining steps, then one pass over the training picks instead of three epochs.
# It is shown beside the others, not sized to decide anything.
_FULL_DEEP: tuple[tuple[str, float | int | str], ...] = (("finetune.epochs", 1),)

FULL = smallest_plan(
    DemoPlan(
        scenes=0,
        cells=2,
        min_scenes=1000,
        rule=SplitRule(strategy="tote", train=0.3, validation=0.1, test=0.6),
        split_name="demo-totes",
        replicates=1000,
        quick=False,
        deep_config="cpu-small",
        deep_overrides=_FULL_DEEP,
    )
)
# The same path on a few hundred scenes, for tests: about one pick in 13 fails, so a quarter of 500
# picks for test holds a handful of failures; blocks of 3 minutes give the split enough groups.
# Less patience and a faster rate for the shallow model; the tiny deep model learns little.
QUICK = DemoPlan(
    scenes=250,
    cells=2,
    min_scenes=150,
    rule=SplitRule(strategy="block", block_minutes=3.0, train=0.6, validation=0.15, test=0.25),
    split_name="demo-blocks",
    replicates=200,
    quick=True,
    deep_config="tiny",
    shallow=ShallowConfig(early_stopping_rounds=20, n_estimators=300, learning_rate=0.1),
)
