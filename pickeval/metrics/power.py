"""Power of ROC AUC comparisons: how large a difference a test set of this many failures and
successes could detect, as R's pROC ``power.roc.test`` computes it.

The normal-theory sample-size formula of Obuchowski & McClish (1997, formula 2) links the number
of cases ``n``, the difference ``delta``, the levels and two variances of the estimated difference:
``V0`` under the null hypothesis and ``VA`` under the alternative,

    n = (z_alpha sqrt(V0) + z_beta sqrt(VA))^2 / delta^2,

where the variances are those of one case (the variance of the estimate times ``n``). For two
correlated curves on the same picks (reference 1, other 2), ``VA = var1 + var2 - 2 cov`` and
``V0 = 2 var1 - 2 cov`` (both curves as good as the reference); the variances come from DeLong's
estimate of the observed pair (pROC's default method) or from a binormal model of each curve
(Obuchowski & McClish 1997, formulas 4 and 5). For one curve against chance, ``V0 = 0.0792 (1 +
1/kappa)`` and ``VA`` is Obuchowski's (2004, formula 3) Hanley-McNeil style approximation at the
AUC, with ``kappa`` controls per case.

"Cases" are the class whose count limits the test: for a pick cell, the failures. A two-sided test
at ``sig_level`` uses ``z`` at ``1 - sig_level / 2``, as pROC does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

from pickeval.metrics.errors import MetricError

__all__ = [
    "ALTERNATIVES",
    "BinormalPair",
    "PairVariance",
    "binormal_pair_variance",
    "detectable_auc",
    "detectable_difference",
    "obuchowski_auc_variance",
    "one_auc_cases",
    "one_auc_power",
    "one_auc_sig_level",
    "paired_cases",
    "paired_power",
    "paired_sig_level",
]

ALTERNATIVES = ("two_sided", "one_sided")
_NORMAL = NormalDist()
_NULL_VARIANCE_ONE_AUC = 0.0792  # Obuchowski 2004: the per-case variance of an AUC of 0.5, kappa 1


def _check_level(name: str, value: float) -> float:
    if not (0.0 < value < 1.0) or not math.isfinite(value):
        msg = f"{name} must lie in (0, 1), got {value}"
        raise MetricError(msg)
    return value


def _z_alpha(sig_level: float, alternative: str) -> float:
    if alternative not in ALTERNATIVES:
        msg = f"alternative {alternative!r}: choose one of {', '.join(ALTERNATIVES)}"
        raise MetricError(msg)
    level = _check_level("sig_level", sig_level)
    return _NORMAL.inv_cdf(1.0 - (level / 2.0 if alternative == "two_sided" else level))


def _level_of(z_alpha: float, alternative: str) -> float:
    tail = 1.0 - _NORMAL.cdf(z_alpha)
    return 2.0 * tail if alternative == "two_sided" else tail


def _positive(name: str, value: float) -> float:
    if not (value > 0.0) or not math.isfinite(value):
        msg = f"{name} must be a positive number, got {value}"
        raise MetricError(msg)
    return value


@dataclass(frozen=True)
class PairVariance:
    """The variances of two correlated AUC estimates (``reference`` and ``other``) and their
    covariance, as estimated on ``n_cases`` cases (1: variances of one case)."""

    reference: float
    other: float
    covariance: float
    n_cases: float

    def __post_init__(self) -> None:
        _positive("n_cases", self.n_cases)
        if self.reference < 0 or self.other < 0:
            msg = f"variances must not be negative, got {self.reference} and {self.other}"
            raise MetricError(msg)

    @property
    def null(self) -> float:
        """Per-case variance of the difference when both curves are the reference."""
        return max(0.0, 2.0 * self.reference - 2.0 * self.covariance) * self.n_cases

    @property
    def alternative(self) -> float:
        """Per-case variance of the observed difference."""
        return max(0.0, self.reference + self.other - 2.0 * self.covariance) * self.n_cases


def _need_variance(variance: PairVariance) -> None:
    if variance.alternative <= 0.0:
        msg = "the difference of the two AUCs has no variance (the scores rank the picks alike)"
        raise MetricError(msg)


def paired_power(
    difference: float,
    variance: PairVariance,
    *,
    n_cases: float | None = None,
    sig_level: float = 0.05,
    alternative: str = "two_sided",
) -> float:
    """Power to detect an AUC ``difference`` on ``n_cases`` cases (default: those of ``variance``)."""
    _need_variance(variance)
    n = variance.n_cases if n_cases is None else _positive("n_cases", n_cases)
    z_alpha = _z_alpha(sig_level, alternative)
    z_beta = (math.sqrt(n * difference**2) - z_alpha * math.sqrt(variance.null)) / math.sqrt(
        variance.alternative
    )
    return _NORMAL.cdf(z_beta)


def paired_cases(
    difference: float,
    variance: PairVariance,
    *,
    sig_level: float = 0.05,
    power: float = 0.8,
    alternative: str = "two_sided",
) -> float:
    """Cases needed to detect ``difference`` with ``power`` (controls: the same ratio as observed)."""
    _need_variance(variance)
    if difference == 0.0:
        return math.inf
    z_alpha = _z_alpha(sig_level, alternative)
    z_beta = _NORMAL.inv_cdf(_check_level("power", power))
    root = z_alpha * math.sqrt(variance.null) + z_beta * math.sqrt(variance.alternative)
    return root**2 / difference**2


def paired_sig_level(
    difference: float,
    variance: PairVariance,
    *,
    power: float = 0.8,
    alternative: str = "two_sided",
) -> float:
    """The level at which ``difference`` would be detected with ``power`` on these cases."""
    _need_variance(variance)
    if variance.null <= 0.0:
        msg = "the null variance of the difference is zero: no level can be solved for"
        raise MetricError(msg)
    z_beta = _NORMAL.inv_cdf(_check_level("power", power))
    z_alpha = (
        math.sqrt(variance.n_cases * difference**2) - z_beta * math.sqrt(variance.alternative)
    ) / math.sqrt(variance.null)
    return _level_of(z_alpha, alternative)


def detectable_difference(
    variance: PairVariance,
    *,
    n_cases: float | None = None,
    sig_level: float = 0.05,
    power: float = 0.8,
    alternative: str = "two_sided",
) -> float:
    """The smallest AUC difference detected with ``power`` at ``sig_level`` on ``n_cases`` cases
    (default: those of ``variance``): the formula solved for ``delta``."""
    n = variance.n_cases if n_cases is None else _positive("n_cases", n_cases)
    z_alpha = _z_alpha(sig_level, alternative)
    z_beta = _NORMAL.inv_cdf(_check_level("power", power))
    return (z_alpha * math.sqrt(variance.null) + z_beta * math.sqrt(variance.alternative)) / math.sqrt(n)


# One curve against chance (Obuchowski, Lieber & Wians 2004)


def obuchowski_auc_variance(auc: float, kappa: float) -> float:
    """Per-case variance of an AUC estimate at ``auc`` with ``kappa`` controls per case (formula 3)."""
    _positive("kappa", kappa)
    a = _NORMAL.inv_cdf(min(max(auc, 1e-300), 1.0 - 1e-16)) * 1.414  # 1.414 as printed in the paper
    return 0.0099 * math.exp(-(a**2) / 2.0) * ((5.0 * a**2 + 8.0) + (a**2 + 8.0) / kappa)


def _one_auc_parts(auc: float, kappa: float) -> tuple[float, float, float]:
    if not 0.5 < auc < 1.0:
        msg = f"auc must lie in (0.5, 1) for a test against chance, got {auc}"
        raise MetricError(msg)
    return _NULL_VARIANCE_ONE_AUC * (1.0 + 1.0 / kappa), obuchowski_auc_variance(auc, kappa), auc - 0.5


def one_auc_power(
    auc: float, *, n_cases: float, n_controls: float, sig_level: float = 0.05, alternative: str = "two_sided"
) -> float:
    """Power of the test that an AUC of ``auc`` differs from 0.5 on these cases and controls."""
    kappa = _positive("n_controls", n_controls) / _positive("n_cases", n_cases)
    v0, va, delta = _one_auc_parts(auc, kappa)
    z_alpha = _z_alpha(sig_level, alternative)
    return _NORMAL.cdf((math.sqrt(n_cases * delta**2) - z_alpha * math.sqrt(v0)) / math.sqrt(va))


def one_auc_cases(
    auc: float, *, kappa: float, sig_level: float = 0.05, power: float = 0.8, alternative: str = "two_sided"
) -> float:
    """Cases needed (controls: ``kappa`` per case) to tell an AUC of ``auc`` from chance."""
    v0, va, delta = _one_auc_parts(auc, _positive("kappa", kappa))
    z_alpha = _z_alpha(sig_level, alternative)
    z_beta = _NORMAL.inv_cdf(_check_level("power", power))
    return (z_alpha * math.sqrt(v0) + z_beta * math.sqrt(va)) ** 2 / delta**2


def one_auc_sig_level(
    auc: float, *, n_cases: float, n_controls: float, power: float = 0.8, alternative: str = "two_sided"
) -> float:
    """The level at which an AUC of ``auc`` is told from chance with ``power``."""
    kappa = _positive("n_controls", n_controls) / _positive("n_cases", n_cases)
    v0, va, delta = _one_auc_parts(auc, kappa)
    z_beta = _NORMAL.inv_cdf(_check_level("power", power))
    return _level_of((math.sqrt(n_cases * delta**2) - z_beta * math.sqrt(va)) / math.sqrt(v0), alternative)


def detectable_auc(
    *,
    n_cases: float,
    n_controls: float,
    sig_level: float = 0.05,
    power: float = 0.8,
    alternative: str = "two_sided",
    tolerance: float = 1e-10,
) -> float:
    """The smallest AUC told from chance with ``power``: the cases formula solved for the AUC by
    bisection (pROC uses ``uniroot`` with its default tolerance, about 1e-4)."""
    kappa = _positive("n_controls", n_controls) / _positive("n_cases", n_cases)
    z_alpha = _z_alpha(sig_level, alternative)
    z_beta = _NORMAL.inv_cdf(_check_level("power", power))

    def excess(auc: float) -> float:  # cases needed at ``auc`` minus the cases there are
        v0, va, delta = _one_auc_parts(auc, kappa)
        return (z_alpha * math.sqrt(v0) + z_beta * math.sqrt(va)) ** 2 / delta**2 - n_cases

    low, high = 0.5 + 1e-12, 1.0 - 1e-12
    if excess(high) > 0.0:
        msg = f"{n_cases:g} cases are too few to tell any AUC below 1 from chance at this power"
        raise MetricError(msg)
    while high - low > tolerance:  # excess falls as the AUC grows
        middle = (low + high) / 2.0
        if excess(middle) > 0.0:
            low = middle
        else:
            high = middle
    return (low + high) / 2.0


# Binormal curves (Obuchowski & McClish 1997, table 1)


@dataclass(frozen=True)
class BinormalPair:
    """Two binormal ROC curves (``a``: separation, ``b``: spread ratio) with the correlations of their
    scores among controls (``rn``) and cases (``ra``); ``fpr`` bounds a partial AUC, None for the
    full area."""

    a1: float
    b1: float
    a2: float
    b2: float
    rn: float
    ra: float
    fpr1: tuple[float, float] | None = None
    fpr2: tuple[float, float] | None = None


def _quantile(p: float) -> float:
    if p <= 0.0:
        return -math.inf
    if p >= 1.0:
        return math.inf
    return _NORMAL.inv_cdf(p)


def _cdf(x: float) -> float:
    return 0.0 if x == -math.inf else 1.0 if x == math.inf else _NORMAL.cdf(x)


def _f_g(a: float, b: float, fpr: tuple[float, float] | None) -> tuple[float, float]:
    e1 = math.exp(-(a**2) / (2.0 * (1.0 + b**2)))
    e2 = 1.0 + b**2
    if fpr is None:
        return e1 * (2.0 * math.pi * e2) ** -0.5, -e1 * a * b * (2.0 * math.pi * e2**3) ** -0.5
    c1, c2 = ((_quantile(f) + a * b / e2) * math.sqrt(e2) for f in fpr)
    e3 = _cdf(c1) - _cdf(c2)
    e4 = math.exp(-(c1**2) / 2.0) - math.exp(-(c2**2) / 2.0)
    f = e1 * (2.0 * math.pi * e2) ** -0.5 * e3
    # The sign of e4 as pROC has it (its source notes it contradicts the paper's printed formula).
    g = e1 * (2.0 * math.pi * e2) ** -1.0 * -e4 - a * b * e1 * (2.0 * math.pi * e2**3) ** -0.5 * e3
    return f, g


def binormal_pair_variance(pair: BinormalPair, *, kappa: float) -> PairVariance:
    """Per-case variances and covariance of the two (partial) AUCs (formulas 4 and 5)."""
    _positive("kappa", kappa)
    f1, g1 = _f_g(pair.a1, pair.b1, pair.fpr1)
    f2, g2 = _f_g(pair.a2, pair.b2, pair.fpr2)

    def var(f: float, g: float, a: float, b: float) -> float:
        return f**2 * (1.0 + b**2 / kappa + a**2 / 2.0) + g**2 * b**2 * (1.0 + kappa) / (2.0 * kappa)

    a1, b1, a2, b2, rn, ra = pair.a1, pair.b1, pair.a2, pair.b2, pair.rn, pair.ra
    cov = (
        f1 * f2 * (ra + rn * b1 * b2 / kappa + ra**2 * a1 * a2 / 2.0)
        + g1 * g2 * (b1 * b2 * (rn**2 + kappa * ra**2) / (2.0 * kappa))
        + f1 * g2 * (ra**2 * a1 * b2 / 2.0)
        + f2 * g1 * (ra**2 * a2 * b1 / 2.0)
    )
    return PairVariance(var(f1, g1, a1, b1), var(f2, g2, a2, b2), cov, 1.0)
