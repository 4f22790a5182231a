"""Draws of a group (scene) bootstrap: how often each group enters each replicate.

Picks of one scene are correlated, so a replicate draws whole groups with replacement: G draws
out of G groups, i.e. a multinomial count per group. Counts are drawn in fixed blocks of
replicates, each from its own child of ``numpy.random.SeedSequence(seed)``, so a seed gives the
same replicates however many threads consume the blocks and whichever function consumes them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics.errors import MetricError

if TYPE_CHECKING:
    from collections.abc import Iterator

    from numpy.typing import NDArray

# Replicates per block of counts; fixed, because it decides which child seed draws which replicate.
REPLICATES_PER_BLOCK = 8


def check_replicates(n_replicates: int) -> int:
    if not isinstance(n_replicates, int | np.integer) or n_replicates < 2:
        msg = f"n_replicates must be an integer >= 2, got {n_replicates!r}; 1000 is usual"
        raise MetricError(msg)
    return int(n_replicates)


def block_seeds(seed: int | None, n_replicates: int) -> list[np.random.SeedSequence]:
    n_blocks = -(-n_replicates // REPLICATES_PER_BLOCK)
    return np.random.SeedSequence(seed).spawn(n_blocks)


def block_counts(block_seed: np.random.SeedSequence, n_groups: int, n_rows: int) -> NDArray[np.int32]:
    """Counts of shape (n_rows, n_groups): row r says how often each group is drawn in that replicate."""
    rng = np.random.default_rng(block_seed)
    draws = rng.integers(0, n_groups, size=(REPLICATES_PER_BLOCK, n_groups), dtype=np.int64)[:n_rows]
    draws += (np.arange(n_rows, dtype=np.int64) * n_groups)[:, np.newaxis]
    counts = np.bincount(draws.ravel(), minlength=n_rows * n_groups)
    return counts.reshape(n_rows, n_groups).astype(np.int32)


def iter_blocks(
    seed: int | None, n_groups: int, n_replicates: int
) -> Iterator[tuple[int, np.random.SeedSequence, int]]:
    """(first replicate, child seed, rows) of each block of replicates, in order."""
    for i, child in enumerate(block_seeds(seed, n_replicates)):
        first = i * REPLICATES_PER_BLOCK
        yield first, child, min(REPLICATES_PER_BLOCK, n_replicates - first)


def scene_resample_counts(n_groups: int, *, n_replicates: int, seed: int | None = None) -> NDArray[np.int32]:
    """How often each of ``n_groups`` groups is drawn in each replicate, shape (n_replicates, n_groups).

    The very draws every bootstrap of this package makes with the same ``seed`` and group count
    (groups numbered in sorted order of their labels). Each row sums to ``n_groups``.
    """
    if n_groups < 1:
        msg = f"n_groups must be positive, got {n_groups}"
        raise MetricError(msg)
    n_replicates = check_replicates(n_replicates)
    out = np.empty((n_replicates, n_groups), dtype=np.int32)
    for first, child, rows in iter_blocks(seed, n_groups, n_replicates):
        out[first : first + rows] = block_counts(child, n_groups, rows)
    return out
