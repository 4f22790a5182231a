"""Random labelled scores for the metric tests: heavy ties, constant scores, correlated scenes."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import NDArray

SEEDS = (0, 1, 2, 3, 4)


def tied_scores(seed: int, n: int = 400) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Labels 0/1 and scores rounded to one decimal (many ties within and across classes)."""
    rng = np.random.default_rng(seed)
    y = (rng.random(n) < 0.4 + 0.2 * rng.random()).astype(np.int64)
    s = np.round(np.clip(rng.normal(0.45 + 0.15 * y, 0.2), 0.0, 1.0), 1).astype(np.float64)
    return y, s


def constant_scores(seed: int, n: int = 50) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    rng = np.random.default_rng(seed)
    y = np.zeros(n, dtype=np.int64)
    y[rng.choice(n, size=n // 3, replace=False)] = 1
    return y, np.full(n, 0.5)


def scenes(
    seed: int, n_groups: int = 60, picks_per_group: int = 8
) -> tuple[NDArray[np.bool_], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Labels, two scores and scene ids with a shared per-scene effect (picks of a scene correlate)."""
    rng = np.random.default_rng(seed)
    groups = np.repeat(np.arange(n_groups), rng.integers(1, 2 * picks_per_group, n_groups))
    scene_effect = rng.normal(size=n_groups)[groups]
    y = rng.random(groups.size) < 1.0 / (1.0 + np.exp(-(scene_effect + rng.normal(size=groups.size))))
    s1 = np.round(0.5 * scene_effect + 1.0 * y + rng.normal(size=groups.size), 1)
    s2 = np.round(s1 + rng.normal(size=groups.size), 1)
    return y, s1, s2, groups
