"""Failure breakdown at matched acceptance: which failures a model avoids compared with a baseline.

At each acceptance rate of a grid, each model accepts its top share of picks (``score >=``
threshold, ties accepted together; see :mod:`pickeval.metrics.operating`). Among accepted picks
we count every failure code, and compare model with baseline at the same rate: a relative change
of -0.38 for ``mispick`` reads "38 % fewer mispicks among accepted picks at the same acceptance".

Intervals come from a scene bootstrap: per group, the accepted picks and failures at every grid
point are counted once, so all replicates are one matrix product of the draw counts with those
tables. Thresholds stay at their full-data values in every replicate (the interval reflects which
scenes were logged, not the re-tuning of thresholds).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from pickeval.metrics._checks import confidence_level, finite_scores, group_codes
from pickeval.metrics.errors import MetricError
from pickeval.metrics.operating import acceptance_thresholds
from pickeval.metrics.resample import block_counts, check_replicates, iter_blocks
from pickeval.schemas.outcomes import FAILURE_CODES, Outcome

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

# Blocks of draws per matrix product (8 replicates each): 64 rows x groups of float64 at a time.
_BLOCKS_PER_PRODUCT = 8

DEFAULT_ACCEPTANCE_GRID: tuple[float, ...] = tuple(np.round(np.linspace(0.05, 1.0, 20), 10).tolist())


@dataclass(frozen=True)
class RatesWithInterval:
    """Point estimates and percentile-interval bounds, each of shape (rates, failure codes)."""

    estimate: NDArray[np.float64]
    low: NDArray[np.float64]
    high: NDArray[np.float64]


@dataclass(frozen=True)
class FailureBreakdown:
    """Failure rates among accepted picks, per acceptance rate (rows) and failure code (columns).

    Rates are shares of accepted picks; NaN where a model accepts nothing. ``relative_change`` is
    model rate / baseline rate - 1, NaN where the baseline has no such failure.
    """

    acceptance: NDArray[np.float64]
    codes: tuple[str, ...]
    model_threshold: NDArray[np.float64]
    baseline_threshold: NDArray[np.float64]
    model_acceptance: NDArray[np.float64]  # realised share accepted (>= requested where scores tie)
    baseline_acceptance: NDArray[np.float64]
    model_rate: RatesWithInterval
    baseline_rate: RatesWithInterval
    relative_change: RatesWithInterval
    confidence: float
    n_replicates: int
    n_groups: int


def _check_outcomes(outcomes: ArrayLike) -> NDArray[np.intp]:
    """Outcome codes (ints) or the outcome names the SQL views give (``'multipick'``, ...) as codes."""
    codes = np.asarray(outcomes)
    if codes.ndim == 1 and codes.dtype.kind in "UO":
        by_name = {o.code_name: o.value for o in Outcome}
        names = [str(v) for v in codes.tolist()]
        unknown_names = sorted({n for n in names if n not in by_name})
        if unknown_names:
            msg = f"outcomes holds unknown names {unknown_names[:5]}; valid names are {list(by_name)}"
            raise MetricError(msg)
        codes = np.array([by_name[n] for n in names], dtype=np.intp)
    if codes.ndim != 1 or not np.issubdtype(codes.dtype, np.integer):
        msg = (
            "outcomes must be a one-dimensional array of Outcome codes (ints) or names (text), "
            f"got dtype {codes.dtype} and shape {codes.shape}"
        )
        raise MetricError(msg)
    known = np.array([o.value for o in Outcome])
    unknown = np.setdiff1d(np.unique(codes), known)
    if unknown.size:
        msg = f"outcomes holds unknown codes {unknown[:5].tolist()}; valid codes are {known.tolist()}"
        raise MetricError(msg)
    return codes.astype(np.intp)


def _group_tables(
    outcomes: NDArray[np.intp],
    score: NDArray[np.float64],
    thresholds: NDArray[np.float64],
    groups: NDArray[np.intp],
    n_groups: int,
) -> NDArray[np.float64]:
    """Per group, accepted picks then each failure code among them, shape (G, K * (1 + C)) by rate."""
    n_rates = thresholds.size
    # Thresholds fall as the rate grows, so a pick accepted at one rate is accepted at all higher ones;
    # the first rate accepting it is where its count enters the running sum over rates.
    first_rate = np.searchsorted(-thresholds, -score, side="left")
    cell = groups * (n_rates + 1) + first_rate
    size = n_groups * (n_rates + 1)
    tables = [np.bincount(cell, minlength=size)]
    tables += [np.bincount(cell[outcomes == code], minlength=size) for code in FAILURE_CODES]
    stacked = np.stack(tables, axis=-1).reshape(n_groups, n_rates + 1, len(tables))
    return np.cumsum(stacked, axis=1)[:, :n_rates, :].reshape(n_groups, -1).astype(np.float64)


def _product_dtype(counts: NDArray[np.int32], column_totals: NDArray[np.float64]) -> type[np.floating]:
    """float32 where every replicate total of this batch is exact in it (its product runs twice as fast).

    A replicate's total is a sum of non-negative integers (draw count x group count), bounded by the
    batch's largest draw count x the column's full-data total; float32 holds every integer up to
    2**24 exactly, and no partial sum of the product exceeds the total."""
    bound = float(counts.max(initial=0)) * float(column_totals.max(initial=0.0))
    return np.float32 if bound < 2.0**24 else np.float64


def _rates(table: NDArray[np.float64], n_rates: int) -> NDArray[np.float64]:
    """Rows of summed group tables (..., K * (1 + C)) to rates (..., K, C)."""
    shaped = table.reshape(*table.shape[:-1], n_rates, 1 + len(FAILURE_CODES))
    with np.errstate(invalid="ignore", divide="ignore"):
        return shaped[..., 1:] / shaped[..., :1]


def failure_breakdown(
    outcomes: ArrayLike,
    y_score: ArrayLike,
    baseline_score: ArrayLike,
    *,
    groups: ArrayLike,
    acceptance: ArrayLike = DEFAULT_ACCEPTANCE_GRID,
    n_replicates: int = 1000,
    seed: int | None = None,
    confidence: float = 0.95,
) -> FailureBreakdown:
    """Failure rates of a model and a baseline among the picks each accepts at each ``acceptance`` rate.

    ``outcomes`` are :class:`~pickeval.schemas.outcomes.Outcome` codes or names per pick; ``groups`` are
    scene ids for the scene bootstrap (the same draws as every bootstrap here with this ``seed``).
    """
    codes = _check_outcomes(outcomes)
    model = finite_scores(y_score, codes.size, name="y_score")
    baseline = finite_scores(baseline_score, codes.size, name="baseline_score")
    group_ids, n_groups = group_codes(groups, codes.size)
    confidence = confidence_level(confidence)
    n_replicates = check_replicates(n_replicates)
    rates = np.atleast_1d(np.asarray(acceptance, dtype=np.float64))
    if rates.ndim != 1 or rates.size == 0:
        msg = "acceptance must be a non-empty one-dimensional grid of rates in [0, 1]"
        raise MetricError(msg)
    model_threshold = acceptance_thresholds(model, rates)
    baseline_threshold = acceptance_thresholds(baseline, rates)
    n_rates = rates.size
    tables = np.concatenate(
        (
            _group_tables(codes, model, model_threshold, group_ids, n_groups),
            _group_tables(codes, baseline, baseline_threshold, group_ids, n_groups),
        ),
        axis=1,
    )
    width = tables.shape[1] // 2
    totals = tables.sum(axis=0)
    replicate_totals = np.empty((n_replicates, tables.shape[1]))
    # Draw blocks are stacked into one tall product: few large BLAS calls beat many small ones.
    blocks = list(iter_blocks(seed, n_groups, n_replicates))
    tables32 = tables.astype(np.float32)
    for start in range(0, len(blocks), _BLOCKS_PER_PRODUCT):
        batch = blocks[start : start + _BLOCKS_PER_PRODUCT]
        counts = np.concatenate([block_counts(child, n_groups, rows) for _, child, rows in batch])
        first = batch[0][0]
        dtype = _product_dtype(counts, totals)
        product = counts.astype(dtype) @ (tables32 if dtype is np.float32 else tables)
        replicate_totals[first : first + counts.shape[0]] = product
    model_reps = _rates(replicate_totals[:, :width], n_rates)
    baseline_reps = _rates(replicate_totals[:, width:], n_rates)
    with np.errstate(invalid="ignore", divide="ignore"):
        change_reps = model_reps / baseline_reps - 1.0
    change_reps[~np.isfinite(change_reps)] = np.nan

    def summary(estimate: NDArray[np.float64], replicates: NDArray[np.float64]) -> RatesWithInterval:
        alpha = 1.0 - confidence
        with warnings.catch_warnings():
            # A code never seen among accepted picks has only NaN replicates: its bounds are NaN.
            warnings.simplefilter("ignore", RuntimeWarning)
            low, high = np.nanquantile(replicates, [alpha / 2.0, 1.0 - alpha / 2.0], axis=0)
        return RatesWithInterval(estimate=estimate, low=low, high=high)

    model_rate = _rates(totals[:width], n_rates)
    baseline_rate = _rates(totals[width:], n_rates)
    with np.errstate(invalid="ignore", divide="ignore"):
        change = model_rate / baseline_rate - 1.0
    change[~np.isfinite(change)] = np.nan
    n = codes.size
    return FailureBreakdown(
        acceptance=rates,
        codes=tuple(code.code_name for code in FAILURE_CODES),
        model_threshold=model_threshold,
        baseline_threshold=baseline_threshold,
        model_acceptance=totals[:width].reshape(n_rates, -1)[:, 0] / n,
        baseline_acceptance=totals[width:].reshape(n_rates, -1)[:, 0] / n,
        model_rate=summary(model_rate, model_reps),
        baseline_rate=summary(baseline_rate, baseline_reps),
        relative_change=summary(change, change_reps),
        confidence=confidence,
        n_replicates=n_replicates,
        n_groups=n_groups,
    )
