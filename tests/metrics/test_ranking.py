from __future__ import annotations

import numpy as np
import pytest
from sklearn import metrics as skm

from pickeval.metrics import average_precision_score, precision_recall_curve, roc_auc_score, roc_curve
from pickeval.metrics.ranking import midranks

from ._data import SEEDS, constant_scores, tied_scores


@pytest.mark.parametrize("seed", SEEDS)
def test_auc_matches_sklearn_with_heavy_ties(seed: int) -> None:
    y, s = tied_scores(seed)
    assert roc_auc_score(y, s) == pytest.approx(skm.roc_auc_score(y, s), abs=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_auc_of_constant_scores_is_one_half(seed: int) -> None:
    y, s = constant_scores(seed)
    assert roc_auc_score(y, s) == 0.5 == skm.roc_auc_score(y, s)


def test_auc_counts_a_tie_one_half() -> None:
    # One success above one failure, one tied: (1 + 0.5) / 2.
    assert roc_auc_score([1, 0, 1], [0.9, 0.5, 0.5]) == 0.75


def test_midranks_average_tied_positions() -> None:
    np.testing.assert_array_equal(midranks(np.array([3.0, 1.0, 3.0, 2.0])), [3.5, 1.0, 3.5, 2.0])


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("drop_intermediate", [True, False])
@pytest.mark.parametrize("data", [tied_scores, constant_scores])
def test_roc_curve_matches_sklearn(seed: int, drop_intermediate: bool, data: object) -> None:
    y, s = data(seed)  # type: ignore[operator]
    ours = roc_curve(y, s, drop_intermediate=drop_intermediate)
    theirs = skm.roc_curve(y, s, drop_intermediate=drop_intermediate)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("drop_intermediate", [True, False])
@pytest.mark.parametrize("data", [tied_scores, constant_scores])
def test_precision_recall_curve_matches_sklearn(seed: int, drop_intermediate: bool, data: object) -> None:
    y, s = data(seed)  # type: ignore[operator]
    ours = precision_recall_curve(y, s, drop_intermediate=drop_intermediate)
    theirs = skm.precision_recall_curve(y, s, drop_intermediate=drop_intermediate)
    for a, b in zip(ours, theirs, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("data", [tied_scores, constant_scores])
def test_average_precision_matches_sklearn(seed: int, data: object) -> None:
    y, s = data(seed)  # type: ignore[operator]
    assert average_precision_score(y, s) == pytest.approx(skm.average_precision_score(y, s), abs=1e-12)


@pytest.mark.parametrize(
    ("y", "s", "message"),
    [
        ([0, 1, 1], [0.1, 0.2], "has 2 values but y_true has 3"),
        ([1, 1, 1], [0.1, 0.2, 0.3], "only successes"),
        ([0, 0], [0.1, 0.2], "only failures"),
        ([0, 1, 2], [0.1, 0.2, 0.3], "only 0"),
        ([0, 1], [0.1, np.nan], "NaN"),
        ([0, 1], [0.1, np.inf], "infinite"),
        ([], [], "empty"),
    ],
)
def test_bad_input_names_the_argument(y: list[int], s: list[float], message: str) -> None:
    for function in (roc_auc_score, roc_curve, precision_recall_curve, average_precision_score):
        with pytest.raises(ValueError, match=message):
            function(y, s)
