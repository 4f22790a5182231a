"""Power formulas pinned where mutation testing (``make mutation``) found them unpinned: the published
examples have b = 1 and kappa = 1, where ``b**2`` and ``b**3`` or ``* kappa`` and ``/ kappa`` agree.
The binormal derivatives are checked against numerical derivatives of the binormal AUC, the partial
area over the whole FPR range against the full area, and the refusals and defaults by name."""

from __future__ import annotations

import math
from dataclasses import astuple
from statistics import NormalDist

import numpy as np
import pytest
from scipy import integrate  # type: ignore[import-untyped]  # scipy comes with scikit-learn, no stubs
from scipy.stats import norm  # type: ignore[import-untyped]

from pickeval.metrics.errors import MetricError
from pickeval.metrics.power import (
    BinormalPair,
    PairVariance,
    _f_g,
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

PHI = NormalDist().cdf
CURVES = [(1.2, 0.7), (0.8, 1.6), (2.1, 1.0), (-0.4, 2.3)]
VARIANCE = PairVariance(reference=0.0021, other=0.0018, covariance=0.0009, n_cases=60)


def _auc(a: float, b: float) -> float:
    return PHI(a / math.sqrt(1.0 + b * b))


@pytest.mark.parametrize(("a", "b"), CURVES)
def test_the_full_area_derivatives_are_those_of_the_binormal_auc(a: float, b: float) -> None:
    h = 1e-6
    d_a = (_auc(a + h, b) - _auc(a - h, b)) / (2 * h)
    d_b = (_auc(a, b + h) - _auc(a, b - h)) / (2 * h)
    f, g = _f_g(a, b, None)
    assert f == pytest.approx(d_a, rel=1e-6)
    assert g == pytest.approx(d_b, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize(("a", "b"), CURVES)
def test_a_partial_area_over_every_false_positive_rate_is_the_full_area(a: float, b: float) -> None:
    """FPR from 0 to 1: the partial derivatives are the full ones, of opposite sign (pROC's bounds
    order), so every variance and covariance is the full area's."""
    f, g = _f_g(a, b, None)
    assert _f_g(a, b, (0.0, 1.0)) == pytest.approx((-f, -g), rel=1e-12)
    assert _f_g(a, b, (1.0, 0.0)) == pytest.approx((f, g), rel=1e-12)
    full = BinormalPair(a, b, 1.5, 0.9, rn=0.4, ra=0.55)
    whole = BinormalPair(a, b, 1.5, 0.9, rn=0.4, ra=0.55, fpr1=(0.0, 1.0), fpr2=(0.0, 1.0))
    got, expected = (astuple(binormal_pair_variance(p, kappa=2.5)) for p in (whole, full))
    assert got == pytest.approx(expected, rel=1e-12)


def test_a_pair_with_no_variance_of_its_difference_is_refused_but_zero_variances_are_allowed() -> None:
    PairVariance(reference=0.0, other=0.002, covariance=0.0, n_cases=10)
    PairVariance(reference=0.002, other=0.0, covariance=0.0, n_cases=10)
    with pytest.raises(MetricError, match=r"^variances must not be negative, got -0\.001 and 0\.002$"):
        PairVariance(reference=-0.001, other=0.002, covariance=0.0, n_cases=10)
    with pytest.raises(MetricError, match=r"^variances must not be negative, got 0\.002 and -0\.001$"):
        PairVariance(reference=0.002, other=-0.001, covariance=0.0, n_cases=10)
    with pytest.raises(MetricError, match=r"^n_cases must be a positive number, got 0$"):
        PairVariance(reference=0.002, other=0.002, covariance=0.0, n_cases=0)
    no_null = PairVariance(reference=0.001, other=0.003, covariance=0.001, n_cases=50)  # V0 = 0
    with pytest.raises(MetricError, match=r"^the null variance of the difference is zero"):
        paired_sig_level(0.05, no_null)
    alike = PairVariance(reference=0.002, other=0.002, covariance=0.002, n_cases=50)
    with pytest.raises(MetricError, match=r"^the difference of the two AUCs has no variance"):
        paired_power(0.05, alike)


def test_no_difference_needs_infinitely_many_cases() -> None:
    assert paired_cases(0.0, VARIANCE) == math.inf
    assert math.isfinite(paired_cases(0.01, VARIANCE))  # any other difference gives a finite count


def test_a_one_sided_level_is_half_the_two_sided_one() -> None:
    two = paired_sig_level(0.04, VARIANCE)
    assert paired_sig_level(0.04, VARIANCE, alternative="one_sided") == pytest.approx(two / 2, rel=1e-12)
    two = one_auc_sig_level(0.7, n_cases=40, n_controls=300)
    one = one_auc_sig_level(0.7, n_cases=40, n_controls=300, alternative="one_sided")
    assert one == pytest.approx(two / 2, rel=1e-12)


def test_the_defaults_are_a_level_of_5_percent_and_a_power_of_80_percent() -> None:
    v = VARIANCE
    assert paired_cases(0.04, v) == paired_cases(0.04, v, sig_level=0.05, power=0.8)
    assert paired_sig_level(0.04, v) == paired_sig_level(0.04, v, power=0.8)
    assert detectable_difference(v) == detectable_difference(v, sig_level=0.05, power=0.8)
    assert one_auc_cases(0.7, kappa=5.0) == one_auc_cases(0.7, kappa=5.0, sig_level=0.05, power=0.8)
    n = 40.0
    assert one_auc_sig_level(0.7, n_cases=n, n_controls=300) == one_auc_sig_level(
        0.7, n_cases=n, n_controls=300, power=0.8
    )
    assert detectable_auc(n_cases=n, n_controls=300) == detectable_auc(
        n_cases=n, n_controls=300, sig_level=0.05, power=0.8
    )


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: paired_power(0.05, VARIANCE, n_cases=-1), "n_cases must be a positive number, got -1"),
        (lambda: paired_cases(0.05, VARIANCE, power=1.0), "power must lie in (0, 1), got 1.0"),
        (lambda: paired_sig_level(0.05, VARIANCE, power=0.0), "power must lie in (0, 1), got 0.0"),
        (lambda: detectable_difference(VARIANCE, n_cases=0), "n_cases must be a positive number, got 0"),
        (lambda: detectable_difference(VARIANCE, power=2.0), "power must lie in (0, 1), got 2.0"),
        (lambda: one_auc_power(0.7, n_cases=0, n_controls=9), "n_cases must be a positive number, got 0"),
        (lambda: one_auc_power(0.7, n_cases=9, n_controls=0), "n_controls must be a positive number, got 0"),
        (lambda: one_auc_cases(0.7, kappa=0.0), "kappa must be a positive number, got 0.0"),
        (lambda: one_auc_cases(0.7, kappa=1.0, power=1.5), "power must lie in (0, 1), got 1.5"),
        (lambda: one_auc_sig_level(0.7, n_cases=0, n_controls=9), "n_cases must be a positive number, got 0"),
        (
            lambda: one_auc_sig_level(0.7, n_cases=9, n_controls=0),
            "n_controls must be a positive number, got 0",
        ),
        (lambda: one_auc_sig_level(0.7, n_cases=9, n_controls=9, power=0), "power must lie in (0, 1), got 0"),
        (lambda: detectable_auc(n_cases=0, n_controls=9), "n_cases must be a positive number, got 0"),
        (lambda: detectable_auc(n_cases=9, n_controls=0), "n_controls must be a positive number, got 0"),
        (lambda: detectable_auc(n_cases=9, n_controls=9, power=1), "power must lie in (0, 1), got 1"),
        (
            lambda: binormal_pair_variance(BinormalPair(1, 1, 1, 1, 0.5, 0.5), kappa=0),
            "kappa must be a positive number, got 0",
        ),
    ],
)
def test_each_refusal_names_its_argument(call: object, message: str) -> None:
    with pytest.raises(MetricError) as err:
        call()  # type: ignore[operator]
    assert str(err.value) == message


def test_the_covariance_is_the_same_with_the_curves_swapped() -> None:
    """Formula 5 is symmetric in the two curves; with a1 != a2 and b1 != b2 a term that mixes their
    indices breaks that."""
    pair = BinormalPair(1.3, 0.6, 0.7, 1.8, rn=0.35, ra=0.6)
    swapped = BinormalPair(0.7, 1.8, 1.3, 0.6, rn=0.35, ra=0.6)
    one, other = (binormal_pair_variance(p, kappa=3.0) for p in (pair, swapped))
    assert one.covariance == pytest.approx(other.covariance, rel=1e-12)
    assert (one.reference, one.other) == pytest.approx((other.other, other.reference), rel=1e-12)


def test_cases_short_of_an_auc_of_one_by_less_than_one_are_too_few() -> None:
    kappa = 4.0
    needed = one_auc_cases(1.0 - 1e-12, kappa=kappa)
    n = needed - 0.5  # half a case short: no AUC below 1 is told from chance
    with pytest.raises(MetricError, match="cases are too few to tell any AUC below 1 from chance"):
        detectable_auc(n_cases=n, n_controls=kappa * n)
    assert detectable_auc(n_cases=needed + 0.5, n_controls=kappa * (needed + 0.5)) < 1.0


def _partial_area(a: float, b: float, low: float, high: float) -> float:
    """The binormal partial AUC, TPR = Phi(a + b Phi^-1(FPR)) integrated over FPR in [low, high]."""
    value, _ = integrate.quad(lambda t: norm.cdf(a + b * norm.ppf(t)), low, high, epsabs=1e-13, epsrel=1e-12)
    return float(value)


@pytest.mark.parametrize(
    ("a", "b", "fpr"), [(1.2, 0.6, (0.0, 0.3)), (0.8, 1.7, (0.1, 0.4)), (2.0, 2.5, (0.05, 0.2))]
)
def test_the_partial_area_derivatives_are_those_of_the_integrated_curve(
    a: float, b: float, fpr: tuple[float, float]
) -> None:
    """Against numerical derivatives of the partial area by quadrature (scipy): bounds given high
    first (pROC's order) give the derivatives themselves, low first both of opposite sign."""
    h = 1e-5
    d_a = (_partial_area(a + h, b, *fpr) - _partial_area(a - h, b, *fpr)) / (2 * h)
    d_b = (_partial_area(a, b + h, *fpr) - _partial_area(a, b - h, *fpr)) / (2 * h)
    assert _f_g(a, b, (fpr[1], fpr[0])) == pytest.approx((d_a, d_b), rel=1e-7)
    assert _f_g(a, b, fpr) == pytest.approx((-d_a, -d_b), rel=1e-7)


def _estimates(
    rng: np.random.Generator, pair: BinormalPair, *, n: int, kappa: float, sims: int
) -> np.ndarray:
    """(a1, b1, a2, b2) estimated from simulated scores, per simulation: controls N(0, 1) and cases
    N(a / b, 1 / b^2) for each test, the two tests' scores correlated rn among controls and ra among
    cases; a = (mean of cases - mean of controls) / sd of cases, b = sd of controls / sd of cases."""

    def pairs(count: int, rho: float) -> np.ndarray:
        cov = np.array([[1.0, rho], [rho, 1.0]])
        return rng.multivariate_normal(np.zeros(2), cov, size=(sims, count))

    controls = pairs(round(kappa * n), pair.rn)
    cases = pairs(n, pair.ra)
    out = []
    for k, (a, b) in enumerate(((pair.a1, pair.b1), (pair.a2, pair.b2))):
        y = a / b + cases[:, :, k] / b
        x = controls[:, :, k]
        sd_y = y.std(axis=1, ddof=1)
        out += [(y.mean(axis=1) - x.mean(axis=1)) / sd_y, x.std(axis=1, ddof=1) / sd_y]
    return np.stack(out, axis=1)


def test_the_binormal_variances_are_the_delta_method_of_estimated_a_and_b() -> None:
    """Obuchowski & McClish's formulas 4 and 5 as the delta method over a and b estimated from
    normal scores, their (co)variances per case measured by simulation, the derivatives f and g
    those checked above: var = f^2 V(a) + g^2 V(b) (the formula has no a-b term of one curve),
    cov = f1 f2 C(a1, a2) + g1 g2 C(b1, b2) + f1 g2 C(a1, b2) + f2 g1 C(a2, b1). With b far from 1
    and kappa far from 1, b^2 / kappa is not b^2 kappa nor b^3 / kappa."""
    pair = BinormalPair(a1=1.3, b1=1.8, a2=0.9, b2=0.55, rn=0.35, ra=0.6)
    kappa, n = 2.5, 400
    est = _estimates(np.random.default_rng(11), pair, n=n, kappa=kappa, sims=6000)
    c = np.cov(est, rowvar=False) * n  # per-case (co)variances of a1, b1, a2, b2
    f1, g1 = _f_g(pair.a1, pair.b1, None)
    f2, g2 = _f_g(pair.a2, pair.b2, None)
    got = binormal_pair_variance(pair, kappa=kappa)
    assert got.reference == pytest.approx(f1**2 * c[0, 0] + g1**2 * c[1, 1], rel=0.06)
    assert got.other == pytest.approx(f2**2 * c[2, 2] + g2**2 * c[3, 3], rel=0.06)
    cov = f1 * f2 * c[0, 2] + g1 * g2 * c[1, 3] + f1 * g2 * c[0, 3] + f2 * g1 * c[2, 1]
    assert got.covariance == pytest.approx(cov, rel=0.06)


@pytest.mark.parametrize("auc", [0.5, 1.0, 1.5, 0.2])
def test_an_auc_outside_the_open_range_is_refused_word_for_word(auc: float) -> None:
    with pytest.raises(MetricError) as refused:
        one_auc_cases(auc, kappa=1.0)
    assert str(refused.value) == f"auc must lie in (0.5, 1) for a test against chance, got {auc}"


def test_the_alternative_and_the_level_are_named_in_their_refusals() -> None:
    with pytest.raises(MetricError) as refused:
        one_auc_cases(0.7, kappa=1.0, alternative="both")
    assert str(refused.value) == "alternative 'both': choose one of two_sided, one_sided"
    with pytest.raises(MetricError) as refused:
        one_auc_cases(0.7, kappa=1.0, sig_level=1.5)
    assert str(refused.value) == "sig_level must lie in (0, 1), got 1.5"


def test_the_one_auc_variance_names_kappa_and_is_finite_at_an_auc_of_one() -> None:
    with pytest.raises(MetricError) as refused:
        obuchowski_auc_variance(0.8, -2.0)
    assert str(refused.value) == "kappa must be a positive number, got -2.0"
    # Clipped just below 1, where the normal quantile is finite (8.2): the variance of a perfect AUC.
    a = NormalDist().inv_cdf(1.0 - 1e-16) * 1.414
    expected = 0.0099 * math.exp(-(a**2) / 2.0) * ((5.0 * a**2 + 8.0) + (a**2 + 8.0) / 2.0)
    assert obuchowski_auc_variance(1.0, 2.0) == pytest.approx(expected, rel=1e-12)
