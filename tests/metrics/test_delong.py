"""DeLong against the published values of R's pROC on its aSAH data set (see shared/oracles/README.md)."""

from __future__ import annotations

import csv
from typing import TYPE_CHECKING

import numpy as np
import pytest
from sklearn import metrics as skm

from pickeval.metrics import delong, delong_covariance, delong_test
from tests.support.shared import SHARED, require_shared

from ._data import SEEDS, constant_scores, tied_scores

if TYPE_CHECKING:
    from numpy.typing import NDArray

ORACLES = SHARED / "oracles"
TOL = 1e-12


@pytest.fixture(scope="module")
def asah() -> tuple[NDArray[np.bool_], dict[str, NDArray[np.float64]]]:
    path = require_shared(ORACLES / "aSAH.csv")
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    y = np.array([row["outcome"] == "Poor" for row in rows])
    return y, {name: np.array([float(row[name]) for row in rows]) for name in ("s100b", "ndka", "wfns")}


def test_asah_shape(asah: tuple[NDArray[np.bool_], dict[str, NDArray[np.float64]]]) -> None:
    y, _ = asah
    assert (y.size, int(y.sum())) == (113, 41)


def test_aucs_variances_and_covariances(
    asah: tuple[NDArray[np.bool_], dict[str, NDArray[np.float64]]],
) -> None:
    y, m = asah
    result = delong_covariance(y, np.stack((m["wfns"], m["ndka"], m["s100b"])))
    np.testing.assert_allclose(
        result.aucs, [0.823678861788618, 0.611957994579946, 0.73136856368563685], rtol=0, atol=TOL
    )
    cov = result.covariance
    np.testing.assert_allclose(
        np.diag(cov), [0.00146991470882363, 0.0031908105493913, 0.00266868245717244], rtol=0, atol=TOL
    )
    assert cov[0, 1] == pytest.approx(-0.000532967856762438, abs=TOL)
    assert cov[1, 2] == pytest.approx(-0.000756164938056579, abs=TOL)
    assert cov[2, 0] == pytest.approx(0.00119615567376754, abs=TOL)
    np.testing.assert_allclose(cov, cov.T, rtol=0, atol=0)


def test_interval_of_ndka(asah: tuple[NDArray[np.bool_], dict[str, NDArray[np.float64]]]) -> None:
    y, m = asah
    result = delong(y, m["ndka"])
    assert result.auc == pytest.approx(0.611957994579946, abs=TOL)
    assert result.variance == pytest.approx(0.0031908105493913, abs=TOL)
    assert (result.low, result.high) == pytest.approx((0.501244999271703, 0.722670989888189), abs=TOL)


@pytest.mark.parametrize(
    ("first", "second", "z", "p"),
    [
        ("wfns", "s100b", 2.20898359144091, 0.0271757822291882),
        ("wfns", "ndka", 2.79777591868904, 0.00514557970691098),
        ("ndka", "s100b", -1.39077002573558, 0.164295175223054),
    ],
)
def test_paired_tests(
    asah: tuple[NDArray[np.bool_], dict[str, NDArray[np.float64]]],
    first: str,
    second: str,
    z: float,
    p: float,
) -> None:
    y, m = asah
    result = delong_test(y, m[first], m[second])
    assert result.z == pytest.approx(z, abs=TOL)
    assert result.p_value == pytest.approx(p, abs=TOL)
    assert result.difference == pytest.approx(result.auc1 - result.auc2, abs=0)


def test_interval_of_the_difference(asah: tuple[NDArray[np.bool_], dict[str, NDArray[np.float64]]]) -> None:
    y, m = asah
    result = delong_test(y, m["wfns"], m["s100b"])
    assert (result.low, result.high) == pytest.approx((0.0104061769564846, 0.174214419249478), abs=TOL)


def _naive_delong_variance(y: NDArray[np.int64], s: NDArray[np.float64]) -> float:
    """The O(m n) definition: pairwise kernel, sample variances of its row and column means."""
    pos, neg = s[y == 1], s[y == 0]
    kernel = (pos[:, None] > neg[None, :]) + 0.5 * (pos[:, None] == neg[None, :])
    return float(np.var(kernel.mean(1), ddof=1) / pos.size + np.var(kernel.mean(0), ddof=1) / neg.size)


@pytest.mark.parametrize("seed", SEEDS)
def test_fast_midrank_algorithm_equals_the_pairwise_definition(seed: int) -> None:
    y, s = tied_scores(seed)
    result = delong(y, s)
    assert result.auc == pytest.approx(skm.roc_auc_score(y, s), abs=1e-12)
    assert result.variance == pytest.approx(_naive_delong_variance(y, s), rel=1e-10)


def test_constant_scores_have_zero_variance_and_identical_scores_do_not_differ() -> None:
    y, s = constant_scores(0)
    assert delong(y, s).variance == pytest.approx(0.0, abs=1e-15)
    y, s = tied_scores(0)
    same = delong_test(y, s, s.copy())
    assert (same.difference, same.variance, same.z, same.p_value) == (0.0, 0.0, 0.0, 1.0)


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="at least two"):
        delong([1, 0, 0], [0.3, 0.2, 0.1])
    with pytest.raises(ValueError, match=r"shape \(k, n\)"):
        delong_covariance([1, 0], np.zeros((1, 1, 2)))
    with pytest.raises(ValueError, match="y_score2 has 2 values"):
        delong_test([1, 0, 1], [0.1, 0.2, 0.3], [0.1, 0.2])
    with pytest.raises(ValueError, match="confidence"):
        delong([1, 0, 1, 0], [0.1, 0.2, 0.3, 0.4], confidence=95)
