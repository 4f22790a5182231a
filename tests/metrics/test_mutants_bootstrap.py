"""The BCa interval where its bias correction is decided by ties and by one-sided replicates, pinned
where mutation testing (``make mutation``) found it unpinned: scipy's BCa (the oracle of
test_intervals.py) counts no ties, and continuous replicates never sit on one side only."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm  # type: ignore[import-untyped]  # scipy comes with scikit-learn, no stubs

from pickeval.metrics.bootstrap import bca_interval

SYMMETRIC_JACKKNIFE = np.array([0.70, 0.71, 0.72])  # deviations cancel: no acceleration


def _expected(replicates: np.ndarray, share_below: float, confidence: float = 0.95) -> tuple[float, float]:
    """Efron's BCa with zero acceleration: levels Phi(2 z0 + z_alpha)."""
    z0 = norm.ppf(share_below)
    alpha = 1.0 - confidence
    levels = [norm.cdf(2 * z0 + norm.ppf(q)) for q in (alpha / 2, 1 - alpha / 2)]
    low, high = np.quantile(replicates, levels)
    return float(low), float(high)


def test_replicates_tied_with_the_estimate_count_one_half_each() -> None:
    """Symmetric replicates with a third of them on the estimate: no bias, the percentile interval."""
    replicates = np.concatenate([np.linspace(0.40, 0.49, 40), np.full(40, 0.5), np.linspace(0.51, 0.60, 40)])
    low, high = bca_interval(0.5, replicates, SYMMETRIC_JACKKNIFE, 0.95)
    assert (low, high) == pytest.approx(tuple(np.quantile(replicates, [0.025, 0.975])), abs=1e-12)


def test_more_ties_below_shift_the_interval_by_the_half_counts() -> None:
    replicates = np.concatenate([np.linspace(0.40, 0.49, 30), np.full(20, 0.5), np.linspace(0.51, 0.60, 50)])
    got = bca_interval(0.5, replicates, SYMMETRIC_JACKKNIFE, 0.95)
    assert got == pytest.approx(_expected(replicates, (30 + 10) / 100), abs=1e-12)


@pytest.mark.parametrize(("side", "share"), [("above", 0.5 / 200), ("below", 1 - 0.5 / 200)])
def test_replicates_all_on_one_side_are_kept_half_a_replicate_inside(side: str, share: float) -> None:
    offsets = np.linspace(0.01, 0.2, 200)
    replicates = 0.5 + offsets if side == "above" else 0.5 - offsets
    got = bca_interval(0.5, replicates, SYMMETRIC_JACKKNIFE, 0.95)
    assert got == pytest.approx(_expected(replicates, share), abs=1e-12)
