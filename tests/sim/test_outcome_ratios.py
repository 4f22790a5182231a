"""Outcome statistics of the cell against the targets of the design, on independent cells.

Targets (success : failure): about 11:1 under the standard policy with the item catalogue, about 4:1
under the random policy, about 2:1 with the package catalogue. Each check uses a band of about three
binomial standard errors around the target's failure share, so a model off by a factor of two fails.
Scenes of one tote are correlated (hard items stay), so the seed is fixed; ``RATIO_SEED`` runs the
same checks on another seed.
"""

from __future__ import annotations

import os
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace

import pytest

from pickeval.schemas.outcomes import OUTCOME_NAMES
from pickeval.sim.cell import PickCell
from pickeval.sim.config import Policy, load_config

SCENES = 700
SETTINGS: dict[str, tuple[str, Policy, float]] = {
    "item-standard": ("item-cell.toml", "standard", 1 / 12),
    "item-random": ("item-cell.toml", "random", 1 / 5),
    "package-standard": ("package-cell.toml", "standard", 1 / 3),
}


def _run(setting: str) -> Counter[str]:
    config_name, policy, _ = SETTINGS[setting]
    seed = int(os.environ.get("RATIO_SEED", "20260312"))
    cfg = replace(load_config(config_name), policy=policy, seed=seed)
    return Counter(
        s.outcome.code_name for s in PickCell(cfg, render_colour=False).run(SCENES) if s.outcome is not None
    )


@pytest.fixture(scope="module")
def outcomes() -> dict[str, Counter[str]]:
    with ProcessPoolExecutor(max_workers=2) as pool:
        return dict(zip(SETTINGS, pool.map(_run, SETTINGS), strict=True))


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
