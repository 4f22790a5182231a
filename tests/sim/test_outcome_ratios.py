"""Outcome statistics of the cell against the targets of the design, on independent cells.

Targets (success : failure): about 11:1 under the standard policy with the item catalogue, about 4:1
under the random policy, about 2:1 with the package catalogue. Each check uses a band of about three
binomial standard errors around the target's failure share, so a model off by a factor of two fails.
Scenes of one tote are correlated (hard items stay), so the seed is fixed; ``RATIO_SEED`` runs the
same checks on another seed. Beside the ratios: the sampled codes follow the physics' own
``probabilities`` (a chi-square per code), and the target's hidden properties cause at least a third
of the expected failures (``p_success_benign`` against ``p_success``).
"""

from __future__ import annotations

import os
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace

import pytest

from pickeval.schemas.outcomes import OUTCOME_NAMES
from pickeval.sim.cell import PickCell
from pickeval.sim.config import Policy, load_cell_config

SCENES = 700
HIDDEN_SHARE_SPREAD = 0.08  # two standard deviations of the hidden properties' share over seeds
# Upper 0.1 % points of the chi-square distribution by degrees of freedom.
CHI2_CRITICAL_0001 = {1: 10.83, 2: 13.82, 3: 16.27, 4: 18.47, 5: 20.52, 6: 22.46}
SETTINGS: dict[str, tuple[str, Policy, float]] = {
    "item-standard": ("item-cell.toml", "standard", 1 / 12),
    "item-random": ("item-cell.toml", "random", 1 / 5),
    "package-standard": ("package-cell.toml", "standard", 1 / 3),
}


@dataclass
class Run:
    """Sampled codes of one setting, the sums of their probabilities, and the hidden properties' cost."""

    counts: Counter[str] = field(default_factory=Counter)
    expected: defaultdict[str, float] = field(default_factory=lambda: defaultdict(float))
    failure: float = 0.0  # sum of 1 - p_success
    hidden: float = 0.0  # sum of p_success_benign - p_success


def _run(setting: str) -> Run:
    config_name, policy, _ = SETTINGS[setting]
    seed = int(os.environ.get("RATIO_SEED", "20260312"))
    cfg = replace(load_cell_config(config_name), policy=policy, seed=seed)
    run = Run()
    for s in PickCell(cfg, render_colour=False).run(SCENES):
        if s.outcome is None or s.physics is None:
            continue
        run.counts[s.outcome.code_name] += 1
        for code, p in s.physics.probabilities.items():
            run.expected[code.code_name] += p
        run.failure += 1.0 - s.physics.p_success
        run.hidden += s.p_success_benign - s.physics.p_success
    return run


@pytest.fixture(scope="module")
def runs() -> dict[str, Run]:
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(zip(SETTINGS, pool.map(_run, SETTINGS), strict=True))


@pytest.fixture(scope="module")
def outcomes(runs: dict[str, Run]) -> dict[str, Counter[str]]:
    return {k: r.counts for k, r in runs.items()}


@pytest.mark.slow
@pytest.mark.parametrize("setting", list(SETTINGS))
def test_failure_share_matches_target(outcomes: dict[str, Counter[str]], setting: str) -> None:
    target = SETTINGS[setting][2]
    counts = outcomes[setting]
    n = sum(counts.values())
    share = 1 - counts["success"] / n
    tolerance = 3 * (target * (1 - target) / n) ** 0.5 + 0.01
    assert abs(share - target) < tolerance, (
        f"{setting}: failure share {share:.3f}, target {target:.3f}, {counts}"
    )


@pytest.mark.slow
def test_policies_and_catalogues_are_ordered(outcomes: dict[str, Counter[str]]) -> None:
    share = {k: 1 - c["success"] / sum(c.values()) for k, c in outcomes.items()}
    assert share["item-standard"] < share["item-random"] < share["package-standard"]


@pytest.mark.slow
def test_every_failure_code_occurs(outcomes: dict[str, Counter[str]]) -> None:
    total = sum(outcomes.values(), Counter())
    missing = [code for code in OUTCOME_NAMES if total[code] == 0]
    assert not missing, f"codes never produced: {missing}; counts {total}"


@pytest.mark.slow
@pytest.mark.parametrize("setting", list(SETTINGS))
def test_sampled_codes_follow_the_physics_probabilities(runs: dict[str, Run], setting: str) -> None:
    # Codes of one scene are drawn from its own distribution: the counts per code match the sums of
    # the probabilities. Codes expected fewer than 5 times are pooled, as a chi-square test needs.
    run = runs[setting]
    observed: list[float] = []
    expected: list[float] = []
    pooled_o, pooled_e = 0.0, 0.0
    for code in OUTCOME_NAMES:
        if run.expected[code] >= 5:
            observed.append(run.counts[code])
            expected.append(run.expected[code])
        else:
            pooled_o, pooled_e = pooled_o + run.counts[code], pooled_e + run.expected[code]
    if pooled_e > 0:
        observed.append(pooled_o)
        expected.append(pooled_e)
    statistic = sum((o - e) ** 2 / e for o, e in zip(observed, expected, strict=True))
    dof = len(observed) - 1
    assert statistic < CHI2_CRITICAL_0001[dof], (
        f"{setting}: chi-square {statistic:.1f} on {dof} degrees of freedom (p < 0.001); "
        f"{run.counts} against {dict(run.expected)}"
    )


@pytest.mark.slow
@pytest.mark.parametrize("setting", ["item-standard", "package-standard"])
def test_hidden_properties_cause_a_third_of_the_failures(runs: dict[str, Run], setting: str) -> None:
    # The share is a third or more over long runs (39 % on the information audit's 8,200 picks, 32-41 %
    # on four seeds of 2,500 scenes), but one seed of 700 scenes spreads it widely: 26-37 % on eight
    # seeds (sd 0.04), as the items of a tote stay and fail again. So one seed is held to a third less
    # two of those deviations; a cell whose hidden properties hardly matter (1 % before they were
    # made binding) fails by far.
    run = runs[setting]
    share = run.hidden / run.failure
    assert share >= 1 / 3 - HIDDEN_SHARE_SPREAD, (
        f"{setting}: hidden properties cause {share:.0%} of the expected failures"
    )
