"""Power of AUC comparisons against R pROC's ``power.roc.test``: its test suite's values on the aSAH
data (see shared/oracles/README.md), its binormal example (Obuchowski & McClish 1997, example 2) and
Obuchowski et al. 2004, table 4."""

from __future__ import annotations

import csv
import math
from typing import TYPE_CHECKING

import numpy as np
import pytest

from pickeval.metrics.delong import delong_covariance
from pickeval.metrics.power import (
    BinormalPair,
    PairVariance,
    binormal_pair_variance,
    detectable_auc,
    detectable_difference,
    obuchowski_auc_variance,
    one_auc_cases,
    one_auc_power,
    one_auc_sig_level,
    paired_cases,
    paired_power,
    paired_sig_level,
)
from tests.support.shared import SHARED, require_shared

if TYPE_CHECKING:
    from numpy.typing import NDArray

TOL = 1e-6  # pROC's tests compare with tolerance 1e-6 (relative, as testthat's expect_equal)


@pytest.fixture(scope="module")
def ndka_wfns() -> tuple[float, PairVariance]:
    """DeLong's covariance of the ndka (roc1, the reference) and wfns (roc2) curves of aSAH."""
    path = require_shared(SHARED / "oracles" / "aSAH.csv")
    with path.open(newline="") as handle:
        rows = list(csv.DictReader(handle))
    y: NDArray[np.bool_] = np.array([row["outcome"] == "Poor" for row in rows])
    scores = np.stack([np.array([float(row[n]) for row in rows]) for n in ("ndka", "wfns")])
    result = delong_covariance(y, scores)
    cov = result.covariance
    variance = PairVariance(cov[0, 0], cov[1, 1], cov[0, 1], n_cases=result.n_positive)
    return float(result.aucs[0] - result.aucs[1]), variance


def test_two_curves_with_delong_variance(ndka_wfns: tuple[float, PairVariance]) -> None:
    delta, variance = ndka_wfns
    assert variance.n_cases == 41
    assert paired_power(delta, variance) == pytest.approx(0.7131594, rel=TOL)
    cases = paired_cases(delta, variance, power=0.9)
    assert cases == pytest.approx(64.77777, rel=TOL)
    assert cases * 72 / 41 == pytest.approx(113.7561, rel=TOL)  # controls at the observed ratio
    assert paired_sig_level(delta, variance, power=0.9) == pytest.approx(0.1836639, rel=TOL)


def test_the_detectable_difference_is_the_one_detected_with_that_power(
    ndka_wfns: tuple[float, PairVariance],
) -> None:
    _, variance = ndka_wfns
    smallest = detectable_difference(variance, power=0.8)
    assert paired_power(smallest, variance) == pytest.approx(0.8, abs=1e-12)
    assert paired_power(-smallest, variance) == pytest.approx(0.8, abs=1e-12)  # two-sided
    assert paired_cases(smallest, variance, power=0.8) == pytest.approx(41, rel=1e-12)
    # four times the cases halve it; a stricter level makes it larger
    assert detectable_difference(variance, n_cases=164) == pytest.approx(smallest / 2, rel=1e-12)
    assert detectable_difference(variance, sig_level=0.05 / 3) > smallest
    # by hand: z(0.975) sd0 + z(0.8) sdA, with the raw variances of the estimates
    sd0 = math.sqrt(2 * variance.reference - 2 * variance.covariance)
    sda = math.sqrt(variance.reference + variance.other - 2 * variance.covariance)
    assert smallest == pytest.approx(1.959963984540054 * sd0 + 0.8416212335729143 * sda, rel=1e-12)


def test_one_curve_against_chance() -> None:
    assert one_auc_power(0.73, n_cases=41, n_controls=72) == pytest.approx(0.9897453, rel=TOL)
    assert one_auc_sig_level(0.73, n_cases=41, n_controls=72, power=0.95) == pytest.approx(
        0.009238584, rel=TOL
    )
    # pROC's r.s100b has AUC 0.7313686 (41 cases, 72 controls)
    assert one_auc_power(0.73136856368563685, n_cases=41, n_controls=72) == pytest.approx(0.9904833, rel=TOL)
    cases = one_auc_cases(0.73136856368563685, kappa=1.7, power=0.95)
    assert cases == pytest.approx(29.29764, rel=TOL) and cases * 1.7 == pytest.approx(49.806, rel=TOL)
    assert one_auc_cases(0.73136856368563685, kappa=72 / 41, power=0.9) == pytest.approx(23.5598674, rel=TOL)
    assert one_auc_cases(0.73136856368563685, kappa=1, power=0.9) == pytest.approx(29.5697422, rel=TOL)
    # pROC solves with uniroot's default tolerance (about 1e-4 in the AUC)
    assert detectable_auc(n_cases=41, n_controls=72, power=0.95) == pytest.approx(0.6961054, abs=1e-4)
    found = detectable_auc(n_cases=41, n_controls=72, power=0.95)
    assert one_auc_power(found, n_cases=41, n_controls=72) == pytest.approx(0.95, abs=1e-8)


def test_the_null_variance_of_an_auc_of_one_half() -> None:
    # at AUC 0.5 the formula gives 0.0099 (8 + 8 / kappa) = 0.0792 (1 + 1 / kappa)
    assert obuchowski_auc_variance(0.5, 1.0) == pytest.approx(0.1584, rel=1e-12)


KAPPAS = (0.25, 0.5, 1, 2, 4)
THETAS = (0.6, 0.7, 0.8, 0.9, 0.95)
# Obuchowski et al. 2004, table 4 (one-sided, level 0.05, power 0.9), as pROC's test has it fixed
CONTROLS: tuple[tuple[int, ...], ...] = (
    (84, 20, 10, 10, 10),
    (101, 25, 10, 10, 10),
    (135, 33, 14, 10, 10),
    (203, 50, 21, 20, 20),
    (340, 84, 40, 40, 40),
)
CASES: tuple[tuple[int, ...], ...] = (
    (334, 80, 40, 40, 40),
    (202, 49, 20, 20, 20),
    (135, 33, 14, 10, 10),
    (102, 25, 11, 10, 10),
    (85, 21, 10, 10, 10),
)


@pytest.mark.parametrize("k", range(len(KAPPAS)))
def test_obuchowski_2004_table_4(k: int) -> None:
    kappa = KAPPAS[k]
    for t, theta in enumerate(THETAS):
        cases = one_auc_cases(theta, kappa=kappa, power=0.9, alternative="one_sided")
        controls = kappa * cases
        # the table prints at least 10 a cell and scales the other count to kappa
        shown_controls = max(10, (10 if math.ceil(cases) < 10 else 0) * kappa, math.ceil(controls))
        shown_cases = max(10, (10 if math.ceil(controls) < 10 else 0) / kappa, math.ceil(cases))
        assert (shown_controls, shown_cases) == (CONTROLS[k][t], CASES[k][t]), (kappa, theta)


def test_binormal_curves_of_obuchowski_and_mcclish_example_2() -> None:
    pair = BinormalPair(2.6, 1, 1.9, 1, rn=0.6, ra=0.6, fpr1=(0, 0.2), fpr2=(0, 0.2))
    variance = binormal_pair_variance(pair, kappa=1)
    assert paired_cases(0.037, variance, power=0.8) == pytest.approx(107.0238, rel=TOL)
    assert paired_sig_level(0.037, PairVariance(*_scaled(variance, 107)), power=0.8) == pytest.approx(
        0.05004012, rel=TOL
    )
    assert paired_power(0.037, variance, n_cases=107) == pytest.approx(0.7999286, rel=TOL)


def _scaled(variance: PairVariance, n: float) -> tuple[float, float, float, float]:
    return (variance.reference / n, variance.other / n, variance.covariance / n, n)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda v: paired_power(0.1, v, sig_level=0.0), "sig_level"),
        (lambda v: paired_power(0.1, v, alternative="less"), "alternative"),
        (lambda v: detectable_difference(v, power=1.0), "power"),
        (lambda v: paired_power(0.1, PairVariance(0.01, 0.01, 0.01, 10)), "no variance"),
        (lambda v: PairVariance(-1, 0.1, 0, 10), "negative"),
        (lambda v: one_auc_power(0.4, n_cases=10, n_controls=10), "chance"),
        (lambda v: detectable_auc(n_cases=1, n_controls=1, power=0.99), "too few"),
    ],
)
def test_bad_arguments_are_refused(call: object, match: str) -> None:
    variance = PairVariance(0.002, 0.003, 0.001, 40)
    with pytest.raises(ValueError, match=match):
        call(variance)  # type: ignore[operator]
