from __future__ import annotations

import numpy as np
import pytest
from sklearn import calibration as skc
from sklearn import metrics as skm

from pickeval.metrics import brier_score_loss, calibration_curve, expected_calibration_error, log_loss

from ._data import SEEDS, constant_scores, tied_scores


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("data", [tied_scores, constant_scores])
def test_brier_and_log_loss_match_sklearn(seed: int, data: object) -> None:
    y, p = data(seed)  # type: ignore[operator]
    assert brier_score_loss(y, p) == pytest.approx(skm.brier_score_loss(y, p), abs=1e-12)
    assert log_loss(y, p) == pytest.approx(skm.log_loss(y, p), abs=1e-12)


def test_log_loss_clips_certain_wrong_predictions_like_sklearn() -> None:
    y, p = [1, 0, 1], [0.0, 1.0, 1.0]
    assert np.isfinite(log_loss(y, p))
    assert log_loss(y, p) == pytest.approx(skm.log_loss(y, p), rel=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("strategy", ["uniform", "quantile"])
@pytest.mark.parametrize("n_bins", [3, 5, 10])
def test_calibration_curve_matches_sklearn(seed: int, strategy: str, n_bins: int) -> None:
    y, p = tied_scores(seed)
    ours = calibration_curve(y, p, n_bins=n_bins, strategy=strategy)  # type: ignore[arg-type]
    theirs = skc.calibration_curve(y, p, n_bins=n_bins, strategy=strategy)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("strategy", ["uniform", "quantile"])
def test_expected_calibration_error_is_the_pick_weighted_gap(seed: int, strategy: str) -> None:
    y, p = tied_scores(seed)
    # Naively: bins as sklearn's searchsorted on the inner edges, one explicit loop.
    edges = np.linspace(0, 1, 11) if strategy == "uniform" else np.percentile(p, np.linspace(0, 100, 11))
    ids = np.searchsorted(edges[1:-1], p)
    gap = sum(
        np.sum(ids == b) * abs(y[ids == b].mean() - p[ids == b].mean()) for b in range(10) if np.any(ids == b)
    )
    assert expected_calibration_error(y, p, n_bins=10, strategy=strategy) == pytest.approx(  # type: ignore[arg-type]
        gap / y.size, abs=1e-12
    )


def test_perfectly_calibrated_bins_have_zero_error() -> None:
    y = np.array([1, 0, 0, 0, 1, 1, 1, 0])
    p = np.array([0.25, 0.25, 0.25, 0.25, 0.75, 0.75, 0.75, 0.75])
    assert expected_calibration_error(y, p, n_bins=2) == 0.0


def test_bad_probabilities_and_options() -> None:
    with pytest.raises(ValueError, match=r"outside \[0, 1\]"):
        brier_score_loss([0, 1], [0.5, 1.5])
    with pytest.raises(ValueError, match="strategy"):
        calibration_curve([0, 1], [0.2, 0.8], strategy="equal")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="n_bins"):
        calibration_curve([0, 1], [0.2, 0.8], n_bins=0)
    with pytest.raises(ValueError, match="NaN"):
        log_loss([0, 1], [np.nan, 0.5])
